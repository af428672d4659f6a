# A bay: landmarks along three sides of a 14 m x 12 m rectangle, start and goal at the open mouth.
# The straight line runs along the mouth, 7 m from the walls in the middle (nothing in view); the
# detour up one wall, across the top and down the other keeps landmarks 2 m away (about 30 m).
#   map=file map.path=bay  (or a copy: map.path=path/to/bay.yaml)
landmarks: [[0.0, 0.0], [0.0, 2.5], [0.0, 5.0], [0.0, 7.5], [0.0, 10.0], [0.0, 12.5],
            [2.5, 12.5], [5.0, 12.5], [7.5, 12.5], [10.0, 12.5], [12.5, 12.5], [15.0, 12.5],
            [15.0, 10.0], [15.0, 7.5], [15.0, 5.0], [15.0, 2.5], [15.0, 0.0]]
start: [2.0, 1.0, 0.0]
goal: [13.0, 1.0]
