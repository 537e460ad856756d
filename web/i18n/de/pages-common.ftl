# What every office page shares: the header, its navigation and the language switch.
skip-to-content = Zum Inhalt springen
nav-main = Hauptmenü
nav-dashboard = Übersicht
nav-fields = Felder
nav-implements = Geräte
nav-devices = Bridges
nav-calibration = Kalibrierung
nav-jobs = Aufträge
nav-users = Benutzer
nav-password = Passwort
nav-tokens = API-Tokens
sign-out = Abmelden
language = Sprache
