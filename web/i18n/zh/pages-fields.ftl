# The field pages: the list of fields, the field form, and a field with its prescription.

## The list of fields
field-new = 新建地块
field-col-field = 地块
field-col-grid = 网格布局
field-col-area = 面积
field-prescription = 处方图
field-col-on-map = 地图位置
field-prescription-yes = 有
field-prescription-none = 无
field-none-yet = 还没有地块。

## The field form
field-name = 名称
field-name-placeholder = 北区 12
field-grid = 网格布局
field-grid-locked = 该地块已有基于此网格布局的处方图，因此网格布局不能更改：如需采用其他布局，请先删除处方图。
field-cell-length = 沿行方向的网格长度
field-cell-width = 沿起始边的网格宽度
field-lean = 起始边相对直角的倾角
field-cells-along = 沿行方向的网格数
field-cells-across = 横跨地块的网格数
field-along-rows = 沿行方向（可选）
field-marks = 参考标记
field-marks-hint = 距起始边的米数，以空格分隔
# Before and after the bridge's key, <b>marker</b>, which stays as it is.
field-marks-help-before = 地块内的标杆或横穿的车辙。驾驶员在每一处按下
field-marks-help-after = 键，作业即以该参考标记确定位置，长行因此不会偏出各自的网格。
field-row-length = 实测行长
field-row-length-hint = 从起始边到远端的米数
# Before and after the bridge's key, <b>pass_end</b>, which stays as it is.
field-row-help-before = 给出行的实际长度后，在远端按下的
field-row-help-after = 也算作一个参考标记，作业会逐趟学习该地块的滑移，使每一趟都按相邻各趟的测量结果校正。未知时请留空：此时以网格的整格作为行长，仅用于趟的检查。
field-place = 地图位置（可选）
field-lat = 角点 O 的纬度
field-lon = 角点 O 的经度
field-bearing = 行的方位角
field-bearing-hint = 自正北顺时针的度数
field-drawing-label = 网格布局示意图

## A field and its prescription
field-cells = { $cells } 个网格
field-edit = 编辑地块
field-delete-confirm = 删除地块 { $name } 及其处方图？已在其上执行过作业的地块会被保留：这些作业的记录需要它。
field-delete = 删除地块
field-rate-map-label = 按处方施用量着色的网格布局
# The upload's file label, in three pieces around <code>m,n,rate</code> and <code>rate</code>.
field-file-1 = 文件：CSV
field-file-2 = 、JSON、带有
field-file-3 = {" "}属性的 GeoJSON 多边形、压缩的区域 Shapefile，或 ISOXML TaskData（压缩包或 TASKDATA.XML）
field-unit = 单位（用于 CSV、GeoJSON 和 Shapefile）
field-rate-attribute = 施用量属性
field-rate-attribute-hint = 用于 Shapefile；留空时自动查找：唯一的数值属性，或名称类似 rate、Tgt_Rate、target 的属性
field-default-rate = 文件未涵盖的网格的施用量
field-check-file = 检查文件
field-cancel = 取消
field-download-csv = 下载处方图（CSV）
field-remove-confirm = 移除 { $name } 的处方图？作业保留其运行时所用的版本；新作业需要重新上传。
field-remove = 移除处方图
