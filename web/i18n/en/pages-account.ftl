# The account pages: signing in, the password, errors, the dashboard, devices, users,
# API tokens and the https help page.

## Shared
acct-full-stop = .
acct-username = Username
acct-password = Password
acct-name = Name
acct-role = Role
acct-done = Done
acct-revoke = Revoke
acct-col-state = State
acct-col-added = Added
acct-col-actions = Actions
acct-state-revoked = revoked
acct-state-online = online
acct-state-offline = offline

## Signing in
acct-sign-in = Sign in
acct-login-wrong = Wrong username or password.
acct-login-throttled = Too many wrong passwords: wait a minute, then try again.
acct-login-busy = The server is busy with other sign-ins: try again in a moment.
acct-login-one-time-expired = That one-time password has expired: ask an administrator to set a new one.
acct-login-ended = Your session has ended (signed out, or unused for a while): please sign in again.
acct-login-expired = The form had expired; please sign in again.

## The password page
acct-pw-must = You signed in with a one-time password. Choose your own before you go on.
acct-pw-changed = Your password is changed.
acct-pw-go-dashboard = Go to the dashboard
# A link to the page the user was on the way to; its address follows in brackets.
acct-pw-go-on = Go on to the page you opened
# Between the address and the link "to the dashboard".
acct-pw-or = , or
acct-pw-to-dashboard = to the dashboard
acct-pw-current = Current password
acct-pw-new = New password (at least 10 characters)
acct-pw-change = Change password

## Errors
acct-error-title = Error { $status }
acct-back-to-dashboard = Back to the dashboard

## The dashboard
# The disk is nearly full: four pieces around "not being stored" (bold) and the setting
# WHEELGRID_MIN_FREE_MB (code).
acct-dash-full-1 = The server's disk is nearly full: bridges' messages are
acct-dash-full-2 = not being stored
acct-dash-full-3 =
    and running jobs are not advancing. Free space on the disk that holds the
      database (or lower
acct-dash-full-4 = ); the bridges keep what they measured and resend it.
acct-dash-running-jobs = Running jobs
acct-dash-no-jobs = No job is running.
acct-dash-start-one = Start one
# Before when a running job started ("5 min ago").
acct-dash-started = started
# Links to a running job's cab page and report.
acct-dash-cab = cab
acct-dash-report = report
acct-dash-devices = Devices
acct-dash-no-devices = No bridge is registered.
acct-dash-add-one = Add one
# Before when a device was last heard from ("5 min ago").
acct-dash-last-seen = last seen
acct-dash-fields = Fields
acct-dash-no-fields = No field yet.
acct-dash-set-one-up = Set one up
acct-dash-no-prescription = no prescription
acct-dash-implements = Implements
# An implement's working width: "3.6 m wide".
acct-dash-wide = { $width } wide
acct-dash-no-implements = No implement yet.
acct-dash-calibrations = Recent calibration runs
acct-dash-runs =
    { $count ->
        [one] { $count } run
       *[other] { $count } runs
    }
# The marker poles' spacing: "poles every 25 m".
acct-dash-poles-every = poles every { $spacing }
acct-dash-none-yet = None yet.
acct-dash-calibrate = Calibrate

## Devices
acct-col-device = Device
acct-col-last-seen = Last seen
acct-device-name-of = Name of device { $name }
acct-rename = Rename
acct-device-revoke-confirm = Revoke { $name }? Its bridge will be disconnected.
acct-devices-register-bridge = Register a bridge
acct-register = Register
# Before the environment variable WHEELGRID_DEVICE_TOKEN (code); acct-device-token-2 follows it.
acct-device-token-1 = The device token, shown this once. Put it in the bridge's environment as
acct-device-token-2 = :

## Users
acct-col-user = User
acct-role-of = Role of { $name }
acct-role-viewer = viewer
acct-role-operator = operator
acct-role-admin = admin
acct-change-role = Change role
acct-new-one-time-for = New one-time password for { $name }
acct-set-one-time = Set one-time password
acct-user-remove-confirm = Remove { $name }? Their tokens and sessions end at once.
acct-remove = Remove
acct-users-add = Add a user
# $time: how long a one-time password works ("72 hours").
acct-users-one-time-note = They sign in with the one-time password given here, within { $time }, and must choose their own first.
acct-one-time-password = One-time password
acct-role-operator-about = operator: works fields, jobs and calibrations
acct-role-viewer-about = viewer: sees everything, changes nothing
acct-role-admin-about = admin: also users and devices
acct-add-user = Add user

## API tokens
# Before "(Authorization: Bearer wgu_...)" (code); acct-tokens-intro-2 follows it.
acct-tokens-intro-1 = A token lets a script or the agronomy software use the REST API as you, with your role
acct-tokens-intro-2 = Give each program its own, and revoke one as soon as it is not needed.
acct-col-token = Token
acct-state-in-use = in use
acct-token-revoke-confirm = Revoke { $name }? Programs using it are refused from now on.
acct-tokens-new = A new token
acct-tokens-for = What it is for
acct-tokens-for-placeholder = agronomy software
acct-tokens-make = Make a token
acct-tokens-shown-once = The token, shown this once. Put it in the program's settings:

## Help: serving https
# Pieces around "https" (bold) and "http://" (code).
acct-https-intro-1 = A browser keeps a phone's or tablet's screen on for a page only when the page comes over
acct-https-intro-2 = (or from the same machine). On the farm's network over plain
acct-https-intro-3 =
    the
    cab page cannot stop the screen from sleeping, and a sleeping phone shows the driver nothing:
    no rate, no warning, no key.
acct-https-already = This server is reached over https: the cab page keeps the screen on.
acct-https-until-then = Until then
acct-https-timeout =
    Set the phone's screen timeout to its longest (Settings, Display, Screen timeout), and keep it
    on its charger in the cab.
acct-https-serving = Serving https on the farm
acct-https-make-cert =
    Whoever runs the office PC does this once. Make a certificate for the names and addresses the
    phones and bridges use (ten years), in the folder the server reads it from:
# After the certificate's command: pieces around "farm-pc" and "192.168.1.20" (code).
acct-https-own-name-1 = with the PC's own name and address in place of
acct-https-own-name-2 = and
acct-https-own-name-3 = .
    Then start the server with it:
# After the server's command: pieces around "https://farm-pc:8443", "cert.pem" and
# "--server https://farm-pc:8443 --ca-cert cert.pem" (code).
acct-https-open-1 = and open
acct-https-open-2 =
    on each phone: the browser asks once whether to trust
    the farm's certificate (install
acct-https-open-3 =
    on the phone to stop it asking). Bridges then
    connect with
acct-https-open-4 = . A farm with its own
    domain can put a proxy holding a public certificate in front instead (Caddy or nginx).
    The project's docs/security.md, "Deploying", says more about both.
