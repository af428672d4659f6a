# The straight line from start to goal crosses 5 m of open space (no landmark within the 5 m
# sensor range between x = 5.5 and x = 10.5); a detour inside the arc of landmarks keeps 2-4 of
# them in view all the way (about 22 m against 16 m).
#   map=file map.path=crossing
landmarks: [[-2.0, 1.5], [-2.0, -1.5], [1.24, 1.81], [1.94, 3.5], [3.05, 4.95], [4.5, 6.06], [6.19, 6.76],
            [8.0, 7.0], [9.81, 6.76], [11.5, 6.06], [12.95, 4.95], [14.06, 3.5], [14.76, 1.81],
            [18.0, 1.5], [18.0, -1.5]]
start: [0.0, 0.0, 0.0]
goal: [16.0, 0.0]
