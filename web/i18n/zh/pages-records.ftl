# Products, the application record, nutrients and notes (issue 30).

## The header
nav-products = 肥料
nav-records = 施肥记录

## Products
prod-title = 肥料 { $name }
prod-intro = 作业所施的肥料及其养分的质量百分比：指定了肥料的作业会在每份记录中给出所施的氮、磷、钾和硫。
prod-product = 肥料
prod-contents = 养分含量
prod-form = 形态
prod-jobs = 作业
prod-actions = 操作
prod-solid = 固体
prod-liquid = 液体
# $density: kg a litre, as typed.
prod-liquid-density = 液体，{ $density } kg/L
prod-name = 名称
prod-n = 氮 (N)
prod-p2o5 = 磷 (P₂O₅)
prod-k2o = 钾 (K₂O)
prod-s = 硫 (S)
prod-density = 密度
prod-density-hint = （kg/L，仅液体）
prod-add = 添加肥料
prod-save = 保存肥料
prod-new = 新肥料
prod-none = 尚无肥料。
prod-delete = 删除
prod-delete-confirm = 删除肥料 { $name }？
prod-kept = 保留：已有作业使用
prod-used = 已有作业使用此肥料，其记录按这些含量计算：名称可以修改，若含量不同请添加新肥料。

## The application record
rec-title = 施肥记录
# $span: the first and the last day.
rec-span = 完成于 { $span } 的施肥
rec-filter = 哪些施肥
rec-from = 从
rec-to = 到
rec-all-fields = 全部地块
rec-show = 显示
rec-print = 打印
rec-farm-name = 农场名称
rec-farm-name-save = 保存名称
rec-none = 此期间没有已完成的作业。
# $name: the job's name.
rec-job = 作业 { $name }
rec-archived = 已归档
rec-area = 作业面积
rec-product = 肥料
rec-no-product = 未指定
rec-amount = 施用量
rec-from-measured = 由排肥传感器测得
rec-from-commanded = 按指令
rec-source = 用量来源
rec-nutrients = 施用的养分
rec-notes = 备注
rec-no-notes = 尚无备注。
# $who: the user's name and the time.
rec-notes-by = 由 { $who }
# $when: the date and time, UTC.
rec-printed = 打印于 { $when }

## Notes
notes-key = 备注
notes-heading = 作业备注
notes-placeholder = 天气、作物、驾驶员……
notes-save = 保存备注
notes-close = 关闭
notes-edit = 修改备注（每个版本都会保留）

## The jobs list's filter
jobs-filter = 筛选作业
jobs-filter-from = 开始于
jobs-filter-to = 至
jobs-filter-show = 筛选
jobs-filter-clear = 全部显示
jobs-product-none = 无
