# The account pages: signing in, the password, errors, the dashboard, devices, users,
# API tokens and the https help page.

## Shared
acct-full-stop = 。
acct-username = 用户名
acct-password = 密码
acct-name = 名称
acct-role = 角色
acct-done = 完成
acct-revoke = 吊销
acct-col-state = 状态
acct-col-added = 添加时间
acct-col-actions = 操作
acct-state-revoked = 已吊销
acct-state-online = 在线
acct-state-offline = 离线

## Signing in
acct-sign-in = 登录
acct-login-wrong = 用户名或密码错误。
acct-login-throttled = 密码错误次数过多：请等一分钟后再试。
acct-login-busy = 服务器正忙于处理其他登录：请稍后再试。
acct-login-one-time-expired = 该一次性密码已过期：请让管理员重新设置一个。
acct-login-ended = 您的会话已结束（已退出，或一段时间未使用）：请重新登录。
acct-login-expired = 表单已过期；请重新登录。

## The password page
acct-pw-must = 您是用一次性密码登录的。继续之前，请设置您自己的密码。
acct-pw-changed = 您的密码已更改。
acct-pw-go-dashboard = 前往概览
# A link to the page the user was on the way to; its address follows in brackets.
acct-pw-go-on = 继续前往您打开的页面
# Between the address and the link "to the dashboard".
acct-pw-or = ，或
acct-pw-to-dashboard = 前往概览
acct-pw-current = 当前密码
acct-pw-new = 新密码（至少 10 个字符）
acct-pw-change = 更改密码

## Errors
acct-error-title = 错误 { $status }
acct-back-to-dashboard = 返回概览

## The dashboard
# The disk is nearly full: four pieces around "not being stored" (bold) and the setting
# WHEELGRID_MIN_FREE_MB (code).
acct-dash-full-1 = 服务器磁盘即将写满：设备发来的消息
acct-dash-full-2 = 未被保存
acct-dash-full-3 = 并且正在进行的作业也停止推进。请在存放数据库的磁盘上腾出空间（或调低
acct-dash-full-4 = ）；设备会保留已测得的数据并重新发送。
acct-dash-running-jobs = 进行中的作业
acct-dash-no-jobs = 没有正在进行的作业。
acct-dash-start-one = 开始一个
# Before when a running job started ("5 min ago").
acct-dash-started = 开始于
# Links to a running job's cab page and report.
acct-dash-cab = 驾驶室
acct-dash-report = 报告
acct-dash-devices = 设备
acct-dash-no-devices = 尚未注册任何设备。
acct-dash-add-one = 添加一个
# Before when a device was last heard from ("5 min ago").
acct-dash-last-seen = 最后在线
acct-dash-fields = 地块
acct-dash-no-fields = 还没有地块。
acct-dash-set-one-up = 新建一个
acct-dash-no-prescription = 无处方图
acct-dash-implements = 农具
# An implement's working width: "3.6 m wide".
acct-dash-wide = 宽 { $width }
acct-dash-no-implements = 还没有农具。
acct-dash-calibrations = 最近的标定行驶
acct-dash-runs = { $count } 次行驶
# The marker poles' spacing: "poles every 25 m".
acct-dash-poles-every = 标杆间距 { $spacing }
acct-dash-none-yet = 还没有。
acct-dash-calibrate = 开始标定

## Devices
acct-col-device = 设备
acct-col-last-seen = 最后在线
acct-device-name-of = 设备 { $name } 的名称
acct-rename = 重命名
acct-device-revoke-confirm = 吊销 { $name }？该设备将被断开连接。
acct-devices-register-bridge = 注册设备
acct-register = 注册
# Before the environment variable WHEELGRID_DEVICE_TOKEN (code); acct-device-token-2 follows it.
acct-device-token-1 = 设备令牌，仅显示这一次。请将其设置到设备的环境变量
acct-device-token-2 = {" "}中：

## Users
acct-col-user = 用户
acct-role-of = { $name } 的角色
acct-role-viewer = 查看者
acct-role-operator = 操作员
acct-role-admin = 管理员
acct-change-role = 更改角色
acct-new-one-time-for = { $name } 的新一次性密码
acct-set-one-time = 设置一次性密码
acct-user-remove-confirm = 删除 { $name }？其令牌和会话将立即失效。
acct-remove = 删除
acct-users-add = 添加用户
# $time: how long a one-time password works ("72 hours").
acct-users-one-time-note = 新用户需在 { $time }内使用此处设置的一次性密码登录，并须先设置自己的密码。
acct-one-time-password = 一次性密码
acct-role-operator-about = 操作员：管理地块、作业和标定
acct-role-viewer-about = 查看者：可查看全部内容，不能更改
acct-role-admin-about = 管理员：还可管理用户和设备
acct-add-user = 添加用户

## API tokens
# Before "(Authorization: Bearer wgu_...)" (code); acct-tokens-intro-2 follows it.
acct-tokens-intro-1 = 令牌让脚本或农艺软件以您的身份、按您的角色使用 REST API
acct-tokens-intro-2 = 请为每个程序单独创建一个令牌，不再需要时立即吊销。
acct-col-token = 令牌
acct-state-in-use = 使用中
acct-token-revoke-confirm = 吊销 { $name }？使用它的程序从现在起将被拒绝。
acct-tokens-new = 新建令牌
acct-tokens-for = 用途
acct-tokens-for-placeholder = 农艺软件
acct-tokens-make = 创建令牌
acct-tokens-shown-once = 令牌仅显示这一次。请将其填入程序的设置中：

## Help: serving https
# Pieces around "https" (bold) and "http://" (code).
acct-https-intro-1 = 只有当页面通过
acct-https-intro-2 = （或从本机）打开时，浏览器才会为该页面让手机或平板的屏幕保持常亮。在农场网络上通过普通的
acct-https-intro-3 = 访问时，驾驶室页面无法阻止屏幕休眠，而休眠的手机不会向驾驶员显示任何内容：没有施用量，没有警告，没有图例。
acct-https-already = 此服务器通过 https 访问：驾驶室页面会让屏幕保持常亮。
acct-https-until-then = 在此之前
acct-https-timeout = 请把手机的屏幕超时设为最长（设置、显示、屏幕超时），并让手机在驾驶室里保持充电。
acct-https-serving = 在农场提供 https
acct-https-make-cert = 由负责办公室电脑的人操作一次即可。为手机和设备所用的名称和地址生成一张证书（有效期十年），放在服务器读取证书的文件夹中：
# After the certificate's command: pieces around "farm-pc" and "192.168.1.20" (code).
acct-https-own-name-1 = 请将其中的
acct-https-own-name-2 = 和
acct-https-own-name-3 = {" "}替换为该电脑自己的名称和地址。然后用它启动服务器：
# After the server's command: pieces around "https://farm-pc:8443", "cert.pem" and
# "--server https://farm-pc:8443 --ca-cert cert.pem" (code).
acct-https-open-1 = 然后在每部手机上打开
acct-https-open-2 = 后，浏览器会询问一次是否信任农场的证书（在手机上安装
acct-https-open-3 = 即可不再询问）。随后，设备通过
acct-https-open-4 = {" "}连接。拥有自己域名的农场也可以改为在前面放置一个持有公共证书的代理（Caddy 或 nginx）。项目的 docs/security.md 中“Deploying”一节对这两种方式有更多说明。
