# js-jobs
