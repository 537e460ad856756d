# What every office page shares: the header, its navigation and the language switch.
skip-to-content = 跳到正文
nav-main = 主菜单
nav-dashboard = 总览
nav-fields = 地块
nav-implements = 农具
nav-devices = 设备
nav-calibration = 标定
nav-jobs = 作业
nav-users = 用户
nav-password = 密码
nav-tokens = API 令牌
sign-out = 退出登录
language = 语言
# The header's choice of the units the pages show rates, amounts and areas in.
units = 单位
units-as_given = 按上传的单位
units-metric = 公制（kg、L、ha）
units-us = 美制（lb、gal、ac）
