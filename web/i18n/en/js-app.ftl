# js-app
# A problem's place in a list of problems: "line 4".
acct-js-line = line { $line }
# A problem with where it is: "line 4, rate_kg_ha: must not be negative".
acct-js-where = { $where }: { $message }
acct-js-server-answered = The server answered { $status }.
# A problem with one number of a box holding a list: "number 2: must be positive".
acct-js-item = number { $n }: { $message }
acct-js-not-saved = Not saved: correct what is marked.
acct-js-registered = Registered { $name }.
# The header's units switch could not reach the server.
acct-js-no-answer = No answer from the server: check the connection and try again.
acct-js-saved = Saved.
# Numbers that cannot be read as typed; $typed is the text in the box.
acct-js-thousands-separator = “{ $typed }” has a thousands separator: write the number without one, such as 1500 or 2.5 (2,5)
acct-js-not-a-number = “{ $typed }” is not a number: write it in digits with at most one decimal point or comma, such as 2.5 or 2,5
acct-js-not-whole = “{ $typed }” is not a whole number as written: write it in digits without a point or comma, such as { $example }
# "1,500": $thousands 1500, $short 1,5, $separator comma or point, $decimal 1,5 (1,1250 for "1,125").
acct-js-ambiguous = “{ $typed }” could be { $thousands } (with a thousands separator) or { $short } (with { $separator ->
        [comma] a decimal comma
       *[point] a decimal point
    }): write { $thousands } for the first, { $decimal } for the second
acct-js-too-large = “{ $typed }” is too large a number
