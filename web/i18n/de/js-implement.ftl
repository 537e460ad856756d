# js-implement
