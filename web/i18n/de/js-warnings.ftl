# js-warnings
