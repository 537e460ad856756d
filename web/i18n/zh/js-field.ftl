# js-field
# The field form's drawing of the grid.
field-fill-in-grid = 填写有效的网格布局即可看到示意图。
field-grid-caption = { $along } × { $across } 个网格，行长 { $length } m，列宽 { $width } m，{ $area } ha。红线是从角点 O 起的起始边。
# After field-grid-caption, when the field has reference marks; $count is their number.
field-grid-caption-marks = 虚线是 { $count } 个参考标记。

# A field's rate map and prescription uploads.
field-no-prescription-yet = 还没有处方图：上传一份即可按施用量为网格着色。
field-summary = { $cells } 个网格（文件给出 { $given } 个），{ $min }–{ $max } { $unit }，平均 { $mean }，全地块共 { $total } { $product_unit }
field-error-line = 行号
field-error-column = 列
field-error-problem = 问题
# Followed by a button for each of the Shapefile's numeric attributes.
field-choose-attribute = 选择施用量属性：
field-preview-not-stored = 预览：尚未保存。
field-preview-title = { $name } 的预览——尚未保存
field-preview-source = 读取自 { $layer }：施用量取自属性 { $attribute }，坐标系为 { $coordinates }。
field-preview-source-overlapping = 读取自 { $layer }：施用量取自属性 { $attribute }，坐标系为 { $coordinates }；{ $cells } 个网格位于重叠的区域下，采用后一个区域的施用量。
field-preview-summary = 文件给出 { $cells } 个网格中的 { $given } 个；施用量 { $min }–{ $max } { $unit }，平均 { $mean }；地块 { $area } 共 { $total } { $product_unit }。
field-every-cell-given = 文件为每个网格都给出了施用量。
# The quoted label is pages-fields.ftl's field-default-rate.
field-left-out-zero = 文件未涵盖的 { $cells } 个网格施用量为 0 { $unit }：那里完全不施用。如非本意，请设置“文件未涵盖的网格的施用量”并重新检查文件。
field-left-out-default = 文件未涵盖的 { $cells } 个网格采用默认施用量 { $rate } { $unit }。
field-replace-prescription = 替换当前处方图
field-store-prescription = 保存此处方图
field-not-checked-default-rate = 未检查：文件未涵盖的网格的施用量：{ $problem }
field-stored = { $name } 已保存：{ $cells } 个网格。
