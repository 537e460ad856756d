# js-warnings

# The driver's keys, as the cab page names them.
warn-key-pass-start = 开始本趟
warn-key-pass-end = 结束本趟
warn-key-pause = 暂停
warn-key-resume = 继续
warn-key-marker = 标杆
# Why the meter was off rate: the end of warn-off-rate after its colon.
warn-cause-meter-stopped = 排量装置停止了。请检查料箱和排量驱动
warn-cause-meter-lag = 排量装置跟随新施用量过慢。如果每次变化都如此，说明农具的排量延迟设置过短
warn-cause-meter-low = 低于指令值。请检查是否堵塞或料箱将空，以及排量校验是否为最新
warn-cause-meter-high = 高于指令值。请检查排量装置的设置，以及排量校验是否为最新
warn-outside-field = 第 { $pass } 趟时在地块外（按计数为网格 { $m }, { $n }）：该处不施用。请驶回地块；如本趟已结束，请按“结束本趟”。
warn-seq-gap = 设备的消息 { $from } 至 { $to } 始终未到达：距离没有丢失，但其间按下的按键丢失了。请检查最近几次按键是否起到了应有的作用。
warn-implausible-pulses = 排量传感器 { $sensor } 每秒计数 { $pulses } 个脉冲，超过排量装置可能的转速：该读数已被舍弃。请检查传感器及其线缆。
warn-implausible-pulses-unknown = 排量传感器 { $sensor } 每秒计得的脉冲多到不可能，超过排量装置可能的转速：该读数已被舍弃。请检查传感器及其线缆。
warn-implausible-speed = 传感器 { $sensor } 的计数相当于农具以 { $speed } km/h 行驶：该读数已被舍弃。请检查传感器及其线缆。
warn-implausible-speed-unknown = 传感器 { $sensor } 的计数相当于农具以不可能的速度行驶：该读数已被舍弃。请检查传感器及其线缆。
warn-sensor-disagreement-more = 在最近 20 m 内，传感器 { $sensor } 测得的距离比用于作业定位的传感器多 { $percent } %：可能是车轮滑移或传感器故障。请检查两个传感器。
warn-sensor-disagreement-less = 在最近 20 m 内，传感器 { $sensor } 测得的距离比用于作业定位的传感器少 { $percent } %：可能是车轮滑移或传感器故障。请检查两个传感器。
warn-sensor-disagreement-unknown = 在最近 20 m 内，传感器 { $sensor } 测得的距离与用于作业定位的传感器不同：可能是车轮滑移或传感器故障。请检查两个传感器。
# $key is a warn-key-* name; $reason is the server's own words (English).
warn-key-ignored = “{ $key }”已被忽略：{ $reason }。
warn-rate-refused = 第 { $pass } 趟中网格 { $m }, { $n } 的处方施用量为 { $rate } { $unit }，超过本作业允许的施用量：该处未施用。请核查处方图。
warn-rate-refused-not-number = 第 { $pass } 趟中网格 { $m }, { $n } 的处方施用量不是数字，本作业不能施用：该处未施用。请核查处方图。
warn-mark-not-found = 第 { $pass } 趟中的“标杆”已被忽略：按计数您在 { $at }，最近的标杆在 { $mark }，相距 { $distance }。请在经过标杆时按“标杆”；如果您当时确实在标杆处，说明滑移校正有误。
warn-position-uncertain = 第 { $pass } 趟中沿行的位置可能偏差多达 { $uncertainty }，超过半个网格：施用量可能会稍早或稍晚变化。如果地块设有标杆，请在下一根标杆处按“标杆”。
warn-pass-length-late = 第 { $pass } 趟测得 { $distance }，而该行长 { $row }：是否按“结束本趟”过晚？如果不是，说明车轮的滑移大于标定值。
warn-pass-length-early = 第 { $pass } 趟测得 { $distance }，而该行长 { $row }：是否按“结束本趟”过早？如果不是，说明车轮的滑移大于标定值。
warn-command-diverged = 对于消息 { $seq }，设备发出的指令与服务器算出的不同；记录以设备为准。这是 wheelgrid 的故障：请连同作业名称一起报告。
# $cause is a warn-cause-* sentence (or the cause's code).
warn-off-rate = 第 { $pass } 趟，从 { $from } 到 { $to }，排量传感器实测 { $measured } { $unit }，而指令为 { $rate }：{ $cause }。
warn-off-rate-section = 第 { $pass } 趟第 { $section } 分段，从 { $from } 到 { $to }，排量传感器实测 { $measured } { $unit }，而指令为 { $rate }：{ $cause }。
# $time is the time of day the bridge was last heard from.
warn-bridge-offline = 自 { $time } 起未收到设备的消息：本页面无法跟踪作业。请检查设备的电源及其与办公室的连接。
warn-bridge-offline-since-start = 自作业开始以来未收到设备的消息：本页面无法跟踪作业。请检查设备的电源及其与办公室的连接。
# A warning this page has no words for: its code, with spaces for the underscores.
warn-unknown = { $code }。
# A warning that came more than once, and one that holds now.
warn-times = { $sentence }（迄今 { $count } 次）
warn-now = 当前：{ $sentence }
