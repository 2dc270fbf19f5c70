# Store: a 12 m x 10 m shop with four aisles of shelves holding coloured products (course robot).
name: store
ceiling_height: 3.0
floor: {color: [170, 170, 165], texture: tiles, texture_scale: 0.5}
ceiling: {color: [240, 240, 240]}
walls:
  - {points: [[0, 0], [12, 0], [12, 10], [0, 10], [0, 0]], color: [225, 225, 215], texture: concrete}
boxes:
  # shelf units (grey), aisles run along x between them
  - {center: [6.0, 2.0], size: [8.0, 0.6], height: 1.6, color: [120, 120, 125], texture: plain}
  - {center: [6.0, 4.5], size: [8.0, 0.6], height: 1.6, color: [120, 120, 125], texture: plain}
  - {center: [6.0, 7.0], size: [8.0, 0.6], height: 1.6, color: [120, 120, 125], texture: plain}
  # products: coloured blocks standing in front of the shelves
  - {center: [3.0, 2.45], size: [0.8, 0.3], height: 0.5, kind: product, color: [220, 30, 30], texture: plain}
  - {center: [5.0, 2.45], size: [0.8, 0.3], height: 0.5, kind: product, color: [30, 160, 40], texture: plain}
  - {center: [7.0, 2.45], size: [0.8, 0.3], height: 0.5, kind: product, color: [30, 60, 220], texture: plain}
  - {center: [9.0, 2.45], size: [0.8, 0.3], height: 0.5, kind: product, color: [240, 200, 20], texture: plain}
  - {center: [4.0, 4.05], size: [0.8, 0.3], height: 0.5, kind: product, color: [240, 120, 20], texture: plain}
  - {center: [6.0, 4.05], size: [0.8, 0.3], height: 0.5, kind: product, color: [150, 40, 200], texture: plain}
  - {center: [8.0, 4.05], size: [0.8, 0.3], height: 0.5, kind: product, color: [20, 190, 190], texture: plain}
  - {center: [3.5, 4.95], size: [0.8, 0.3], height: 0.5, kind: product, color: [220, 30, 30], texture: plain}
  - {center: [6.5, 4.95], size: [0.8, 0.3], height: 0.5, kind: product, color: [240, 200, 20], texture: plain}
  - {center: [5.0, 6.55], size: [0.8, 0.3], height: 0.5, kind: product, color: [30, 60, 220], texture: plain}
  - {center: [8.5, 6.55], size: [0.8, 0.3], height: 0.5, kind: product, color: [30, 160, 40], texture: plain}
landmarks:
  - {id: 1, xy: [0.5, 0.5], color: [230, 40, 40]}
  - {id: 2, xy: [11.5, 0.5], color: [40, 200, 60]}
  - {id: 3, xy: [11.5, 9.5], color: [40, 80, 230]}
  - {id: 4, xy: [0.5, 9.5], color: [230, 200, 30]}
  - {id: 5, xy: [0.4, 3.25], color: [200, 40, 200]}
  - {id: 6, xy: [11.6, 5.75], color: [30, 200, 200]}
  - {id: 7, xy: [6.0, 9.4], color: [240, 120, 20]}
  - {id: 8, xy: [6.0, 0.6], color: [120, 40, 200]}
lights:
  - {region: [0, 0, 6, 10], level: 1.05}
  - {region: [6, 0, 12, 10], level: 0.85}
robot:
  start: [1.0, 1.0, 0.0]
  speed: 0.5
  waypoints:
    - [11.0, 1.0]
    - [11.0, 3.25]
    - [1.0, 3.25]
    - [1.0, 5.75]
    - [11.0, 5.75]
    - [11.0, 8.5]
    - [1.0, 8.5]
    - [1.0, 1.0]
