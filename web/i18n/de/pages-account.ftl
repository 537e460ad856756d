# The account pages: signing in, the password, errors, the dashboard, devices, users,
# API tokens and the https help page.

## Shared
acct-full-stop = .
acct-username = Benutzername
acct-password = Passwort
acct-name = Name
acct-role = Rolle
acct-done = Fertig
acct-revoke = Widerrufen
acct-col-state = Zustand
acct-col-added = Angelegt
acct-col-actions = Aktionen
acct-state-revoked = widerrufen
acct-state-online = online
acct-state-offline = offline

## Signing in
acct-sign-in = Anmelden
acct-login-wrong = Benutzername oder Passwort falsch.
acct-login-throttled = Zu viele falsche Passwörter: Warten Sie eine Minute und versuchen Sie es dann erneut.
acct-login-busy = Der Server ist mit anderen Anmeldungen beschäftigt: Versuchen Sie es gleich noch einmal.
acct-login-one-time-expired = Dieses Einmalpasswort ist abgelaufen: Bitten Sie einen Administrator, ein neues zu setzen.
acct-login-ended = Ihre Sitzung ist beendet (abgemeldet oder eine Weile nicht genutzt): Bitte melden Sie sich erneut an.
acct-login-expired = Das Formular war abgelaufen; bitte melden Sie sich erneut an.

## The password page
acct-pw-must = Sie haben sich mit einem Einmalpasswort angemeldet. Wählen Sie Ihr eigenes, bevor Sie weitermachen.
acct-pw-changed = Ihr Passwort ist geändert.
acct-pw-go-dashboard = Zur Übersicht
# A link to the page the user was on the way to; its address follows in brackets.
acct-pw-go-on = Weiter zur geöffneten Seite
# Between the address and the link "to the dashboard".
acct-pw-or = , oder
acct-pw-to-dashboard = zur Übersicht
acct-pw-current = Aktuelles Passwort
acct-pw-new = Neues Passwort (mindestens 10 Zeichen)
acct-pw-change = Passwort ändern

## Errors
acct-error-title = Fehler { $status }
acct-back-to-dashboard = Zurück zur Übersicht

## The dashboard
# The disk is nearly full: four pieces around "not being stored" (bold) and the setting
# WHEELGRID_MIN_FREE_MB (code).
acct-dash-full-1 = Die Festplatte des Servers ist fast voll: Nachrichten der Bridges werden
acct-dash-full-2 = nicht gespeichert
acct-dash-full-3 = und laufende Aufträge kommen nicht voran. Schaffen Sie Platz auf der Festplatte mit der Datenbank (oder senken Sie
acct-dash-full-4 = ); die Bridges behalten, was sie gemessen haben, und senden es erneut.
acct-dash-running-jobs = Laufende Aufträge
acct-dash-no-jobs = Kein Auftrag läuft.
acct-dash-start-one = Einen starten
# Before when a running job started ("5 min ago").
acct-dash-started = gestartet
# Links to a running job's cab page and report.
acct-dash-cab = Kabine
acct-dash-report = Bericht
acct-dash-devices = Bridges
acct-dash-no-devices = Keine Bridge ist registriert.
acct-dash-add-one = Eine hinzufügen
# Before when a device was last heard from ("5 min ago").
acct-dash-last-seen = zuletzt gesehen
acct-dash-fields = Felder
acct-dash-no-fields = Noch kein Feld.
acct-dash-set-one-up = Eines anlegen
acct-dash-no-prescription = keine Applikationskarte
acct-dash-implements = Geräte
# An implement's working width: "3.6 m wide".
acct-dash-wide = { $width } breit
acct-dash-no-implements = Noch kein Gerät.
acct-dash-calibrations = Letzte Kalibrierfahrten
acct-dash-runs =
    { $count ->
        [one] { $count } Fahrt
       *[other] { $count } Fahrten
    }
# The marker poles' spacing: "poles every 25 m".
acct-dash-poles-every = Stangen alle { $spacing }
acct-dash-none-yet = Noch keine.
acct-dash-calibrate = Kalibrieren

## Devices
acct-col-device = Bridge
acct-col-last-seen = Zuletzt gesehen
acct-device-name-of = Name der Bridge { $name }
acct-rename = Umbenennen
acct-device-revoke-confirm = { $name } widerrufen? Die Bridge wird getrennt.
acct-devices-register-bridge = Eine Bridge registrieren
acct-register = Registrieren
# Before the environment variable WHEELGRID_DEVICE_TOKEN (code); acct-device-token-2 follows it.
acct-device-token-1 = Das Bridge-Token, nur dieses eine Mal gezeigt. Tragen Sie es in der Umgebung der Bridge als
acct-device-token-2 = {" "}ein:

## Users
acct-col-user = Benutzer
acct-role-of = Rolle von { $name }
acct-role-viewer = Betrachter
acct-role-operator = Bediener
acct-role-admin = Administrator
acct-change-role = Rolle ändern
acct-new-one-time-for = Neues Einmalpasswort für { $name }
acct-set-one-time = Einmalpasswort setzen
acct-user-remove-confirm = { $name } entfernen? Tokens und Sitzungen dieses Benutzers enden sofort.
acct-remove = Entfernen
acct-users-add = Einen Benutzer hinzufügen
# $time: how long a one-time password works ("72 hours").
acct-users-one-time-note = Neue Benutzer melden sich mit dem hier vergebenen Einmalpasswort an, innerhalb von { $time }, und müssen zuerst ein eigenes wählen.
acct-one-time-password = Einmalpasswort
acct-role-operator-about = Bediener: bearbeitet Felder, Aufträge und Kalibrierungen
acct-role-viewer-about = Betrachter: sieht alles, ändert nichts
acct-role-admin-about = Administrator: auch Benutzer und Bridges
acct-add-user = Benutzer hinzufügen

## API tokens
# Before "(Authorization: Bearer wgu_...)" (code); acct-tokens-intro-2 follows it.
acct-tokens-intro-1 = Mit einem Token kann ein Skript oder die Agrarsoftware die REST-API in Ihrem Namen nutzen, mit Ihrer Rolle
acct-tokens-intro-2 = Geben Sie jedem Programm ein eigenes, und widerrufen Sie eines, sobald es nicht mehr gebraucht wird.
acct-col-token = Token
acct-state-in-use = in Gebrauch
acct-token-revoke-confirm = { $name } widerrufen? Programme, die es nutzen, werden ab sofort abgewiesen.
acct-tokens-new = Ein neues Token
acct-tokens-for = Wofür es ist
acct-tokens-for-placeholder = Agrarsoftware
acct-tokens-make = Token erstellen
acct-tokens-shown-once = Das Token, nur dieses eine Mal gezeigt. Tragen Sie es in die Einstellungen des Programms ein:

## Help: serving https
# Pieces around "https" (bold) and "http://" (code).
acct-https-intro-1 = Ein Browser hält den Bildschirm eines Telefons oder Tablets für eine Seite nur dann eingeschaltet, wenn die Seite über
acct-https-intro-2 = kommt (oder vom selben Rechner). Im Netz des Hofs über einfaches
acct-https-intro-3 = kann die Kabinenansicht den Bildschirm nicht am Einschlafen hindern, und ein schlafendes Telefon zeigt dem Fahrer nichts: keine Ausbringmenge, keine Warnung, keine Legende.
acct-https-already = Dieser Server wird über https erreicht: Die Kabinenansicht hält den Bildschirm eingeschaltet.
acct-https-until-then = Bis dahin
acct-https-timeout = Stellen Sie das Bildschirm-Timeout des Telefons auf den längsten Wert (Einstellungen, Display, Bildschirm-Timeout) und lassen Sie es in der Kabine am Ladegerät.
acct-https-serving = https auf dem Hof bereitstellen
acct-https-make-cert = Wer den Büro-PC betreut, erledigt dies einmal. Erstellen Sie ein Zertifikat für die Namen und Adressen, die Telefone und Bridges verwenden (zehn Jahre gültig), in dem Ordner, aus dem der Server es liest:
# After the certificate's command: pieces around "farm-pc" and "192.168.1.20" (code).
acct-https-own-name-1 = mit dem eigenen Namen und der Adresse des PCs anstelle von
acct-https-own-name-2 = und
acct-https-own-name-3 = . Starten Sie dann den Server damit:
# After the server's command: pieces around "https://farm-pc:8443", "cert.pem" and
# "--server https://farm-pc:8443 --ca-cert cert.pem" (code).
acct-https-open-1 = und öffnen Sie
acct-https-open-2 = auf jedem Telefon: Der Browser fragt einmal, ob er dem Zertifikat des Hofs vertrauen soll (installieren Sie
acct-https-open-3 = auf dem Telefon, damit er nicht mehr fragt). Bridges verbinden sich dann mit
acct-https-open-4 = . Ein Hof mit eigener Domain kann stattdessen einen Proxy mit einem öffentlichen Zertifikat davorschalten (Caddy oder nginx). Mehr zu beidem steht in docs/security.md des Projekts, Abschnitt „Deploying“.
