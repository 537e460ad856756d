# What every office page shares: the header, its navigation and the language switch.
skip-to-content = Skip to content
nav-main = Main
nav-dashboard = Dashboard
nav-fields = Fields
nav-implements = Implements
nav-devices = Devices
nav-calibration = Calibration
nav-jobs = Jobs
nav-users = Users
nav-password = Password
nav-tokens = API tokens
sign-out = Sign out
language = Language
# The header's choice of the units the pages show rates, amounts and areas in.
units = Units
units-as_given = Units as uploaded
units-metric = Metric (kg, L, ha)
units-us = US (lb, gal, ac)
