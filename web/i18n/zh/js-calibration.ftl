# js-calibration
