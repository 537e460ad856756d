# js-app
