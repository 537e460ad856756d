# js-app
# A problem's place in a list of problems: "line 4".
acct-js-line = Zeile { $line }
# A problem with where it is: "line 4, rate_kg_ha: must not be negative".
acct-js-where = { $where }: { $message }
acct-js-server-answered = Der Server antwortete mit { $status }.
# A problem with one number of a box holding a list: "number 2: must be positive".
acct-js-item = Zahl { $n }: { $message }
acct-js-not-saved = Nicht gespeichert: Korrigieren Sie, was markiert ist.
acct-js-registered = { $name } registriert.
# The header's units switch could not reach the server.
acct-js-no-answer = Keine Antwort vom Server: Prüfen Sie die Verbindung und versuchen Sie es noch einmal.
acct-js-saved = Gespeichert.
# Numbers that cannot be read as typed; $typed is the text in the box.
acct-js-thousands-separator = „{ $typed }“ enthält ein Tausendertrennzeichen: Schreiben Sie die Zahl ohne, etwa 1500 oder 2.5 (2,5)
acct-js-not-a-number = „{ $typed }“ ist keine Zahl: Schreiben Sie sie in Ziffern mit höchstens einem Dezimalpunkt oder -komma, etwa 2.5 oder 2,5
acct-js-not-whole = „{ $typed }“ ist so geschrieben keine ganze Zahl: Schreiben Sie sie in Ziffern ohne Punkt oder Komma, etwa { $example }
# "1,500": $thousands 1500, $short 1,5, $separator comma or point, $decimal 1,5 (1,1250 for "1,125").
acct-js-ambiguous = „{ $typed }“ kann { $thousands } (mit Tausendertrennzeichen) oder { $short } (mit { $separator ->
        [comma] Dezimalkomma
       *[point] Dezimalpunkt
    }) bedeuten: Schreiben Sie { $thousands } für das Erste, { $decimal } für das Zweite
acct-js-too-large = „{ $typed }“ ist eine zu große Zahl
