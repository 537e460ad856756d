# The notes box on the report and the cab page (web/static/notes.js).
notes-js-not-saved = The note was not saved.
# $who: the user's name.
notes-js-saved = Saved (by { $who }); every version is kept.
