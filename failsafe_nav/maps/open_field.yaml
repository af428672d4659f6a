# A ring of landmarks around a wide open middle: run map=file map.path=open_field
landmarks: [[0, 0], [4, 0], [8, 0], [12, 0], [16, 0], [20, 0], [20, 4], [20, 8], [20, 12], [20, 16], [20, 20],
            [16, 20], [12, 20], [8, 20], [4, 20], [0, 20], [0, 16], [0, 12], [0, 8], [0, 4]]
start: [2.0, 2.5, 0.0]
goal: [18.0, 17.5]
