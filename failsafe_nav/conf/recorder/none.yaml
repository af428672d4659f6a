# No recordings.
backend: none
episodes: 0
