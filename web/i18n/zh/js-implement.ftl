# js-implement
imp-js-no-counts = 设备未发送 { $sensor } 的计数：请在其传感器中填写排量传感器
imp-js-no-device = 没有可计数的设备：请先注册设备
# $pulses: the pulses counted, a whole number as digits.
imp-js-counting = 正在计数：目前 { $pulses } 个脉冲。
imp-js-restarted = 计数期间设备重启，计数已从头开始：请重新计数
imp-js-counted = 已计 { $pulses } 个脉冲：请称量接取的物料并输入。
