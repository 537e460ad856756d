# js-app
# A problem's place in a list of problems: "line 4".
acct-js-line = 第 { $line } 行
# A problem with where it is: "line 4, rate_kg_ha: must not be negative".
acct-js-where = { $where }：{ $message }
acct-js-server-answered = 服务器返回 { $status }。
# A problem with one number of a box holding a list: "number 2: must be positive".
acct-js-item = 第 { $n } 个数：{ $message }
acct-js-not-saved = 未保存：请更正标出的内容。
acct-js-registered = 已注册 { $name }。
# The header's units switch could not reach the server.
acct-js-no-answer = 服务器没有应答：请检查网络连接后重试。
acct-js-saved = 已保存。
# Numbers that cannot be read as typed; $typed is the text in the box.
acct-js-thousands-separator = “{ $typed }”含有千位分隔符：请不带分隔符书写，例如 1500 或 2.5（2,5）
acct-js-not-a-number = “{ $typed }”不是数字：请用数字书写，最多带一个小数点或小数逗号，例如 2.5 或 2,5
acct-js-not-whole = “{ $typed }”按所写形式不是整数：请用数字书写，不带点或逗号，例如 { $example }
# "1,500": $thousands 1500, $short 1,5, $separator comma or point, $decimal 1,5 (1,1250 for "1,125").
acct-js-ambiguous = “{ $typed }”可能是 { $thousands }（带千位分隔符）或 { $short }（带{ $separator ->
        [comma] 小数逗号
       *[point] 小数点
    }）：前者请写 { $thousands }，后者请写 { $decimal }
acct-js-too-large = “{ $typed }”数值过大
