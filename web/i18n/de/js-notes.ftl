# The notes box on the report and the cab page (web/static/notes.js).
notes-js-not-saved = Die Notiz wurde nicht gespeichert.
# $who: the user's name.
notes-js-saved = Gespeichert (von { $who }); jede Fassung bleibt erhalten.
