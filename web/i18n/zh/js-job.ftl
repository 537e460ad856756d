# js-job
# The job pages' script (web/static/job.js): the live map, the cab page and the report.

## The bridge's link, in words. $duration is "40 s" or "3 min".
job-bridge-online = 设备在线
job-bridge-out-own = 设备无法连接：它按自己的作业副本继续自行排料；这些数据同样是旧的，连接恢复后会补上
job-bridge-out-own-for = 设备已 { $duration } 无法连接：它按自己的作业副本继续自行排料；这些数据同样是旧的，连接恢复后会补上
job-bridge-out-held = 设备无法连接：其控制器保持最后收到的施用量
job-bridge-out-held-for = 设备已 { $duration } 无法连接：其控制器保持最后收到的施用量
job-bridge-silent = 设备已连接，但无消息
job-bridge-offline = 设备离线

## The slip coefficient in force. $coefficient is "2.50 %"; $passes names passes ("pass 3").
job-coefficient-learned = { $coefficient }：在此位置学得的滑移，来自{ $passes }
job-coefficient-now = { $coefficient }，当前生效

## The job's figures, live.
job-cell-outside = 地块之外
job-not-applying = 未施用
job-phase-waiting = 在地头等待
job-phase-applying = 施用中
job-phase-paused = 已暂停
job-phase-turning = 掉头中
job-phase-finished = 已完成
job-direction-forward = 正向
job-direction-reverse = 反向
# $pass is the pass's number, $direction one of the two above.
job-pass-direction = { $pass }（{ $direction }）
# $area is "1.234 ha"; $amount a number; $product its unit ("kg").
job-worked = { $area }，{ $amount } { $product }
job-no-calibration = 无标定
# A section that is shut, in the list of sections' rates.
job-section-off = 关
job-anchors-this-pass = 本趟 { $count } 个
job-measured-none = 无排量传感器，或未做接料试验
job-measured = 最近 5 m { $rate } { $unit }；共 { $amount } { $product }
# The cab's status line, after " · ".
job-cab-meter-none = 排量传感器 –
job-cab-measured = 实测 { $rate }
job-meter-stopped = 排料停止：没有产品排出（第 { $pass } 趟，自 { $from } m 起）。请检查料箱和排料驱动。
job-bearing = 箭头方向为北；作业行方向为北偏 { $bearing }°。

## The report's stays, a pass at a time.
# The "commanded" column: a stay whose rate was held rather than sent.
job-stay-held = 否：保持的施用量
job-stay-commanded = 是
job-stays-count = 第 { $pass } 趟 { $count } 个记录段，记录中共 { $record } 个
# The report lists a pass's first 200 stays; this button lists the rest.
job-stays-more = 显示本趟其余 { $count } 个记录段

## Recomputing the record. $coefficient and $was are "2.50 %"; $cells is $count as shown.
job-recompute-marked = 未重新计算：请更正标出的内容。
job-recompute-current = 当前
job-recompute-recomputed = 重新计算后
job-recompute-same = 若 u = { $coefficient }，没有网格的产品量变化超过 1 %。仍要替换记录吗？
job-recompute-changed = 若 u = { $coefficient }（而非 { $was }），将有 { $count ->
       *[other] { $cells }
    } 个网格的产品量改变（相差超过 1 %）。用重新计算的记录替换当前记录吗？

## The feed's banner. $duration is "5 s" or "2 min".
job-feed-live = 实时
job-feed-connecting = 正在连接服务器…
job-feed-stale = 服务器没有新消息
job-feed-unreachable = 无法连接服务器
# After the two above and how long it has been.
job-feed-old = {" "}— 以下数据已过时
job-feed-for = （已 { $duration }）
job-feed-finished = 作业已完成 — 以下是它最后的数据
# Signed out: the three parts around the link to sign in.
job-feed-signed-out = 已退出登录 —{" "}
job-feed-sign-in = 重新登录
job-feed-to-follow = 以继续跟踪作业

## The cab's keys and what became of each press. $key is a key's name.
job-key-pass-start = 开始本趟
job-key-pass-end = 结束本趟
job-key-pause = 暂停
job-key-resume = 继续
job-key-marker = 标杆
job-press-question = 「{ $key }」已于 { $minutes } min { $seconds } s 前按下，尚未送达作业。保留（按按下时的位置计）还是放弃？
job-press-ignored = 「{ $key }」已送达作业，但未被采用：{ $reason }
job-press-where = 第 { $pass } 趟
job-press-where-end = 第 { $done } 趟完成，下一趟为第 { $next } 趟
# $where is one of the two above.
job-press-confirmed = 「{ $key }」已确认 — { $where }
job-press-confirmed-late = 「{ $key }」已确认 — { $where }；它晚了 { $seconds } s、{ $metres } m 才送达作业，按按下时的位置计
job-press-dropped = 「{ $key }」已放弃
job-press-dropped-more = 「{ $key }」已放弃（其后按下的 { $count } 个也一并放弃）
job-press-refused = 「{ $key }」被拒绝：{ $reason }
job-press-refused-more = 「{ $key }」被拒绝：{ $reason }（其后排队的 { $count } 个未发送）
job-press-cancelled = 「{ $key }」已取消：它可能已送达服务器，再次按下前请检查当前趟
# Why a press is being sent again.
job-problem-unreachable = 无法连接服务器
job-problem-busy = 服务器繁忙
job-problem-status = 服务器返回 { $status }
job-press-retrying = { $problem }，正在重试（{ $attempt }）…
job-press-sending = 正在发送…
# $doing is one of the two above; $queued the keys waiting, separated by commas.
job-press-line = 「{ $key }」— { $doing }
job-press-line-queued = 「{ $key }」— { $doing } 排队中：{ $queued }。

## The screen's wake lock.
# Before a link "serve https", then job-awake-end.
job-awake-sleeps = 屏幕将会休眠（{ $why }）：请把屏幕超时设为“永不”，或
job-awake-https = 改用 https
job-awake-end = 。
job-awake-no-api = 此浏览器无法让屏幕保持常亮
job-awake-http = 普通 http
job-awake-refused = 浏览器拒绝了：{ $reason }
job-awake-on = 作业进行期间屏幕保持常亮。
