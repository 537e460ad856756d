# The calibrations list with its form for a new one, and a calibration setup's page.

## The list and the new-setup form
cal-col-run = 行驶
cal-col-kind = 类型
cal-col-poles-every = 标杆间距
cal-col-runs = 行驶次数
cal-col-implement = 农具
# A setup's kind, as lists and its page show it.
cal-kind-calibration = 标定
cal-kind-validation = 验证
cal-new = 新建标定行驶
cal-implement-first = 请先添加农具：标定测量的正是农具的传感器。
cal-name = 名称
cal-name-placeholder = 北 12 号地块，秋季
cal-implement = 农具
cal-pole-spacing = 标杆间距
cal-kind = 类型
cal-kind-calibration-option = 标定：测量 u
cal-kind-validation-option = 验证：检验一个系数
cal-coefficients-legend = 各传感器行驶时使用的系数
cal-create = 创建

## A setup's page
# After the kind: "poles every 25 m".
cal-poles-every = 标杆间距 { $spacing }
cal-run-count = { $count } 次行驶
cal-delete-setup-confirm = 删除此标定设置及其全部行驶？已用于启动作业的标定设置会随该作业的记录保留。
cal-delete-setup = 删除标定设置
cal-rename = 重命名
cal-slip-coefficient = 滑移系数 u =
cal-least-squares = 最小二乘比例 k = { $k }
cal-pole-by-pole = { $sensor }：逐根标杆
cal-pole-by-pole-caption = { $sensor } 的读数，各次行驶的平均值；误差为 |修正值 − 真值|
cal-th-pole = 标杆
cal-th-true = 真值 (m)
cal-th-raw = 原始值 (m)
cal-th-corrected = 修正值 (m)
cal-th-error-mean = 误差，平均 (m)
cal-th-error-worst = 误差，最大 (m)

## Its runs
cal-runs-title = 行驶
cal-no-runs = 尚未保存任何行驶。
cal-th-run = 行驶
cal-th-how = 方式
cal-th-added = 添加时间
cal-th-poles = 标杆数
cal-th-furthest = 读数与其标杆的最大偏差
cal-th-remove = 移除
cal-run-implausible = — 超出滑移所能解释的范围：是否输入错误？
cal-remove-run-confirm = 移除第 { $number } 次行驶？结果将在不含此次行驶的情况下重新计算；作业保留其开始时使用的系数。
cal-remove-run = 移除第 { $number } 次行驶

## Its plots and the row length it supports
cal-errors-title = 相对误差随距离的变化
cal-errors-alt = 各传感器的相对误差 u_i 随真实距离的变化
cal-capacity-title = 此标定所支持的行长
cal-cell-length = 沿行方向的单元长度
cal-tolerance = 容差
cal-tolerance-hint = （tau，单元长度的 %）
cal-judge-by = 判断依据
cal-judge-mean = 平均误差
cal-judge-max = 最大误差
cal-capacity-alt = 各传感器的剩余误差随真实距离的变化，附容差线

## Adding a run
cal-add-run = 添加行驶
cal-typed-title = 手工记录行驶的输入
cal-th-sensor-raw = { $sensor } 原始值 (m)
cal-add-pole = 添加标杆
cal-save-run = 保存行驶
cal-live-title = 实时，来自设备
# The paragraph is: cal-live-recording [marker, the bridge's key] cal-live-at-each-pole
cal-live-recording = 正在从设备 { $device } 记录：在每根标杆处按
cal-live-at-each-pole = 键。
cal-live-stop = 停止并保存行驶
cal-device = 设备
cal-device-online = （在线）
cal-live-start = 从标杆 0 开始记录
