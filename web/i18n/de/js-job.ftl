# js-job
