# The notes box on the report and the cab page (web/static/notes.js).
notes-js-not-saved = 备注未保存。
# $who: the user's name.
notes-js-saved = 已保存（{ $who }）；每个版本都会保留。
