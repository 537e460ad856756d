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
# The header's choice of the units the pages show rates, amounts and areas in.
units = Einheiten
units-as_given = Einheiten wie hochgeladen
units-metric = Metrisch (kg, L, ha)
units-us = US (lb, gal, ac)
