# The implements list, the implement form and an implement's page with its meter.

## Shared: the list's columns and the implement page's facts
imp-implement = 农具
imp-working-width = 作业幅宽
imp-wheel = 车轮
imp-sensors = 传感器
imp-positions-by = 定位依据
imp-metering-delay = 排肥延迟
imp-sections = 分段
imp-actions = 操作
imp-delete = 删除
imp-delete-confirm = 删除农具 { $name }？已被作业或标定使用过的农具会被保留。
imp-new = 新建农具

## The implement form
imp-name = 名称
imp-wheel-diameter = 地轮直径
imp-sensors-on-wheel = 车轮上的传感器
# $n: the sensor's number, from 1.
imp-sensor-name = 传感器 { $n } 名称
imp-optional = （可选）
imp-sensor-counts = 传感器 { $n } 计数对象
imp-counts-wheel = 地轮
imp-counts-meter = 排肥驱动（排量传感器）
imp-sensor-pulses = 传感器 { $n } 每转脉冲数
imp-sensor-pulses-hint = （P；排量传感器不填）
imp-primary-sensor = 为农具定位的传感器
imp-metering-delay-hint = （从施用量指令到地面达到新施用量的秒数 s：如撒肥圆盘、气力喷杆；0 到 30）
imp-section-widths = 各分段宽度
imp-section-widths-hint = （m，沿行驶方向从左到右，以空格分隔，合计为作业幅宽；整体排肥时留空）

## The implement page: its meter
imp-meter = 排量传感器
imp-meter-sensor = 传感器
imp-product-per-pulse = 每脉冲物料量
# After the product per pulse ("0.0084 kg"); $count: how many catch tests count.
imp-per-pulse-mean = 每脉冲，为 { $count } 次排量校验的平均值
# Around how far apart the catch tests are ("2.1 %"), after the mean.
imp-spread-before = ，相差
imp-spread-after = {""}
imp-per-pulse-unknown = 尚未知：请在下方记录一次排量校验（只有进行过排量校验，作业才会测量排出的物料量）
imp-measured-delay = 实测延迟
# Right after the delay in seconds ("1.4 s").
imp-measured-delay-median = ，即最近作业测得的 { $changes } 次施用量变化的响应时间中位数 (T50)
imp-measured-delay-in-use = ：当前使用的排肥延迟
imp-use-as-delay = 用作排肥延迟
imp-measured-delay-unknown = 尚未测量：进行过排量校验的已完成作业会在每次施用量变化时测量，需要 5 次
imp-catch-tests = 排量校验
imp-no-catch-tests = 尚无记录。
imp-test-made = 时间
imp-test-pulses = 脉冲数
imp-test-caught = 接取量
imp-test-per-pulse = 每脉冲
imp-test-counts = 计入
imp-test-remove = 移除
imp-test-counts-yes = 是
imp-test-counts-no = 否：使用之前的排量传感器进行
imp-test-remove-confirm = 移除此次排量校验？每脉冲物料量将在不含此次校验的情况下重新计算；作业保留其开始时使用的数值。
imp-test-remove-button = 移除

## Recording a catch test
imp-record-title = 记录排量校验
# The paragraph is: imp-record-intro-press [imp-start-counting] imp-record-intro-starts [imp-stop] imp-record-intro-stops
imp-record-intro-press = 接取排肥器转动时排出的物料并称重。设备可以统计排量传感器的脉冲：在排肥器启动时按
imp-record-intro-starts = ，在其停止时按
imp-record-intro-stops = ；也可以直接输入脉冲数。
imp-start-counting = 开始计数
imp-stop = 停止
imp-count-from-bridge = 由设备计数
imp-device = 设备
imp-device-online = （在线）
imp-pulses = 脉冲数
imp-pulses-hint = （接取物料期间排量传感器的脉冲数，1 到 1,000,000,000）
imp-product-caught = 接取的物料量
imp-product-caught-hint = （大于 0，最多 10,000）
imp-measured-in = 计量单位
imp-unit-kg = kg（称重）
imp-unit-litres = 升（液体）
imp-record-submit = 记录排量校验

## Changing an implement
imp-change-title = 修改
imp-calibrations-notice = 已有 { $count } 个标定设置是用此车轮和这些传感器测得的，因此车轮和传感器不能更改（否则其读数将代表不同的距离）；更换车轮或传感器即为新农具。
imp-delete-implement = 删除农具
imp-all = 全部农具
