# js-field
