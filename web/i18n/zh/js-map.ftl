# js-map
