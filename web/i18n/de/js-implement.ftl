# js-implement
imp-js-no-counts = die Bridge sendet keine Zählwerte von { $sensor }: Tragen Sie den Dosiersensor bei ihren Sensoren ein
imp-js-no-device = keine Bridge zum Zählen: Registrieren Sie zuerst die Bridge
# $pulses: the pulses counted, a whole number as digits.
imp-js-counting = Zählt: bisher { $pulses } Impulse.
imp-js-restarted = die Bridge wurde während des Zählens neu gestartet, ihre Zählwerte begannen daher von vorn: Zählen Sie erneut
imp-js-counted = { $pulses } Impulse gezählt: Wiegen Sie das aufgefangene Produkt und geben Sie es ein.
