# The jobs pages: the list and the form that starts one (jobs.html), the live map
# (job.html), the job report (report.html) and the cab page (cab.html).

## The list of jobs and the form that starts one
jobs-job = 作业
jobs-state = 状态
jobs-field = 地块
jobs-device = 设备
jobs-started = 开始时间
jobs-pages = 页面
jobs-state-running = 进行中
jobs-state-finished = 已完成
jobs-link-map = 地图
jobs-link-cab = 驾驶室
jobs-link-report = 报告
jobs-finish-confirm = 结束 { $name }？其设备将被释放，记录不再增加。
jobs-finish = 结束
jobs-archive = 归档 { $name }
# $count: how many jobs are archived.
jobs-archived-summary = 已归档作业（{ $count }）：完整保留，其记录和下载内容保持原样
jobs-bring-back = 恢复 { $name }
jobs-start-heading = 开始作业
jobs-start-needs = 作业需要一个带处方图的地块、一台农具和一台设备。
jobs-name = 名称
jobs-no-prescription = （无处方图）
jobs-implement = 农具
jobs-correction = 采用标定的校正
jobs-correction-none = 无：使用下面的系数
# In a calibration's option: "Spring check (implement 3, 2 runs)".
jobs-calibration-implement = 农具 { $implement }
jobs-calibration-runs =
    { $count ->
       *[other] { $count } 次行驶
    }
jobs-one-coefficient = 或为所有传感器使用同一个滑移系数
jobs-first-pass = 第一趟
jobs-first-pass-forward = 正向，驶离起始边
jobs-first-pass-reverse = 反向，驶向起始边
jobs-start = 开始

## The live map
jobs-cab-page = 驾驶室页面
jobs-as-applied-report = 作业记录报告
jobs-finish-confirm-recompute = 结束 { $name }？其设备将被释放，记录不再增加；之后仍可重新计算。
jobs-finish-job = 结束作业
jobs-connecting = 正在连接服务器…
jobs-map-view = 地图视图
jobs-zoom-in = 放大
jobs-zoom-out = 缩小
jobs-whole-field = 整个地块
jobs-go-to-implement = 转到农具
jobs-follow-implement = 跟随农具
jobs-colour-by = 已作业路段着色依据
jobs-colour-prescribed = 处方施用量
jobs-colour-commanded = 指令施用量
jobs-colour-measured = 实测施用量（排量传感器）
jobs-live-map-label = 按施用量着色的地块，显示农具和已作业的网格
jobs-live-state = 实时状态
jobs-live-cell = 网格
jobs-live-rate = 施用量
jobs-pass = 趟
jobs-distance-corrected = 距离（已校正）
jobs-distance-raw = 距离（原始）
jobs-uncertainty = 沿行方向的不确定度
jobs-anchors = 已采集的参考标记
jobs-anchors-none = 该地块没有参考标记
jobs-slip-coefficient = 滑移系数
jobs-sections = 分段
jobs-sections-none = 无：农具整体排量
jobs-speed = 速度
jobs-flow = 流量
jobs-measured = 实测
jobs-worked = 已作业
jobs-bridge = 设备

## The job report
jobs-product = 物料
jobs-applied = 实施量
jobs-prescribed-worked = 已作业区域的处方量
jobs-applied-against-prescribed = 实施量与处方量对比
jobs-prescribed-field = 整个地块的处方量
jobs-measured-by-meter = 排量传感器实测
jobs-measured-against-commanded = 实测与指令对比
jobs-measured-against-prescribed = 实测与处方对比
jobs-metering-response = 排量响应时间
jobs-coverage = 覆盖
jobs-area-worked = 已作业面积
jobs-of-field = 占地块
jobs-cells-worked = 已作业网格
jobs-cells-missed = 遗漏网格
# $count: how many cells; $cells: the first of them, "(3, 4) (3, 5)".
jobs-cells-missed-some = { $count } 个应施用但从未作业：{ $cells }
jobs-the-job = 作业
jobs-slip-correction = 滑移校正
jobs-stays-recorded = 已记录的记录段
jobs-sealed-record = 封存记录
jobs-sealed-version = 第 { $version } 版，链头
jobs-sealing = 正在封存（作业刚刚结束或重新计算）：请稍后刷新
jobs-not-sealed = 作业结束时封存
jobs-not-commanded = 未按指令
jobs-not-commanded-none = 无：每个记录段都得到了作业为其指令的施用量
# $count: how many stays; $amount: their area and product, "0.0123 ha, 1.5 kg".
jobs-not-commanded-some = { $count } 个记录段，{ $amount }：控制器在此处使用的施用量与作业指令不同（是链路中断时最后收到的施用量），在地图上以斜线标出，并在表格和下载文件中标记
jobs-downloads = 下载：
jobs-slip-heading = 沿行方向的滑移
jobs-report-map-label = 逐网格的实施施用量与处方施用量对比
jobs-report-map-caption = 每个网格的颜色表示其处方施用量。每段已作业路段都以描边叠加绘制在上面，颜色为该处实施的施用量；若参考标记事后对其做了定位，则绘制在定位后的位置。没有描边的网格未获得任何物料。以琥珀色斜线标出的路段未按指令作业：控制器在此处使用的施用量与作业指令不同，是其最后收到的施用量。
jobs-recompute-heading = 使用其他标定重新计算
jobs-recompute-intro = 记录将根据未改动的脉冲和按键日志重新计算。计算从作业当前使用的校正开始；在替换任何内容之前，会先显示将发生的变化。
jobs-calibration = 标定
# After the calibration the job runs with, in the recompute form.
jobs-calibration-the-jobs = （本作业所用）
jobs-recompute-show = 显示将发生的变化
jobs-col-record = 记录
jobs-col-cells-worked = 已作业网格
jobs-col-cells-off = 偏差超过 10 % 的网格
jobs-col-cells-missed = 遗漏网格
jobs-col-applied = 实施
jobs-col-prescribed-worked = 已作业区域的处方
jobs-recompute-replace = 替换记录
jobs-recompute-keep = 保持不变
jobs-off-rate = 施用量偏差
jobs-off-rate-caption = 排量传感器实测施用量与指令施用量的偏差超过作业允许比例、且持续超过 5 m 的位置及其原因
jobs-col-pass = 趟
jobs-col-section = 分段
# Column headings followed by their unit: "from (m)", "to (m)", "cells (m, n)".
jobs-col-from = 起点
jobs-col-to = 终点
jobs-col-cells = 网格
jobs-col-commanded = 指令
jobs-col-measured = 实测
jobs-col-cause = 原因
jobs-cell-by-cell = 逐网格
# $unit: the rate's unit, "kg/ha".
jobs-cells-caption = 处方与实施对比，{ $unit }；偏差超过 10 % 的已标记
jobs-col-prescribed = 处方
jobs-col-difference = 偏差
# Followed by " (ha)".
jobs-col-worked = 已作业
# $unit: the product's unit, "kg".
jobs-col-product-unit = 物料（{ $unit }）
# $count: how many rows the table leaves out.
jobs-more-rows = 另有 { $count } 个已作业网格：下载文件包含全部网格。
jobs-stays = 记录段
# "placed (m, after the fact)": where the anchors placed a stay afterwards.
jobs-col-placed = 定位
jobs-col-placed-after = 事后
# Followed by " (ha)".
jobs-col-area = 面积
jobs-col-rate = 施用量
jobs-col-measured-unit = 实测（{ $unit }）
jobs-col-measured-rate = 实测施用量
jobs-col-section-from-left = （从左起）

## The cab page
jobs-cab-home = wg：wheelgrid 总览
jobs-cab-map = 地图
jobs-finish-confirm-cab = 结束 { $name }？设备将被释放，记录不再增加。
jobs-cab-cell = 网格
jobs-cab-rate = 施用量
jobs-key-pass-start = 开始本趟
jobs-key-pause = 暂停
jobs-key-marker = 标杆
jobs-press-cancel = 取消
jobs-press-keep = 保留：按我按下时的位置计
jobs-press-drop = 丢弃
