# Office: a 20 m x 15 m floor with a corridor (y 6.5..8.5), three rooms above it and two below.
# Colours are RGB 0..255; lengths in m.
name: office
ceiling_height: 2.6
ambient: 1.0
floor: {color: [150, 140, 125], texture: tiles, texture_scale: 0.6}
ceiling: {color: [235, 235, 230]}
walls:
  - {points: [[0, 0], [20, 0], [20, 15], [0, 15], [0, 0]], color: [205, 200, 190], texture: plaster}
  # corridor, doors at x 2..3 and 11..12 (south side) and 3..4, 9..10, 16..17 (north side)
  - {points: [[0, 6.5], [2, 6.5]], color: [190, 200, 210], texture: plaster}
  - {points: [[3, 6.5], [11, 6.5]], color: [190, 200, 210], texture: plaster}
  - {points: [[12, 6.5], [20, 6.5]], color: [190, 200, 210], texture: plaster}
  - {points: [[0, 8.5], [3, 8.5]], color: [210, 190, 170], texture: brick, texture_scale: 0.25}
  - {points: [[4, 8.5], [9, 8.5]], color: [210, 190, 170], texture: brick, texture_scale: 0.25}
  - {points: [[10, 8.5], [16, 8.5]], color: [210, 190, 170], texture: brick, texture_scale: 0.25}
  - {points: [[17, 8.5], [20, 8.5]], color: [210, 190, 170], texture: brick, texture_scale: 0.25}
  # room dividers
  - {points: [[10, 0], [10, 6.5]], color: [180, 205, 180], texture: plaster}
  - {points: [[7, 8.5], [7, 15]], color: [220, 210, 160], texture: concrete}
  - {points: [[14, 8.5], [14, 15]], color: [170, 180, 215], texture: plaster}
boxes:
  # room A (0..7, 8.5..15): desks and a shelf
  - {center: [1.5, 13.8], size: [1.6, 0.8], height: 0.75, color: [140, 95, 55], texture: wood}
  - {center: [5.0, 13.8], size: [1.6, 0.8], height: 0.75, color: [140, 95, 55], texture: wood}
  - {center: [6.6, 11.0], size: [0.4, 2.0], height: 1.9, color: [90, 90, 100], texture: plain}
  # room B (7..14, 8.5..15): meeting table and cabinet
  - {center: [10.5, 12.0], size: [2.4, 1.2], height: 0.75, yaw: 0.2, color: [120, 80, 45], texture: wood}
  - {center: [13.6, 14.4], size: [0.8, 0.5], height: 1.2, color: [200, 200, 205], texture: plain}
  # room C (14..20, 8.5..15): sofa and plant box
  - {center: [18.0, 14.3], size: [2.2, 0.9], height: 0.8, color: [60, 90, 150], texture: carpet}
  - {center: [19.5, 9.2], size: [0.6, 0.6], height: 1.1, color: [60, 130, 60], texture: carpet}
  # room D (0..10, 0..6.5): workstations
  - {center: [2.0, 0.6], size: [2.5, 0.8], height: 0.75, color: [150, 110, 70], texture: wood}
  - {center: [6.0, 0.6], size: [2.5, 0.8], height: 0.75, color: [150, 110, 70], texture: wood}
  - {center: [9.6, 4.0], size: [0.6, 1.6], height: 1.8, color: [100, 100, 110], texture: plain}
  # room E (10..20, 0..6.5): lab benches
  - {center: [15.0, 1.0], size: [6.0, 0.8], height: 0.9, color: [210, 210, 200], texture: plain}
  - {center: [19.5, 4.5], size: [0.6, 2.0], height: 1.5, color: [160, 70, 60], texture: wood}
landmarks:
  - {id: 1, xy: [1.0, 6.8], color: [230, 40, 40]}
  - {id: 2, xy: [5.0, 6.8], color: [40, 200, 60]}
  - {id: 3, xy: [8.0, 8.2], color: [40, 80, 230]}
  - {id: 4, xy: [13.0, 6.8], color: [230, 200, 30]}
  - {id: 5, xy: [15.0, 8.2], color: [200, 40, 200]}
  - {id: 6, xy: [19.2, 7.5], color: [30, 200, 200]}
  - {id: 7, xy: [0.6, 10.0], color: [240, 120, 20]}
  - {id: 8, xy: [4.0, 12.0], color: [120, 40, 200]}
  - {id: 9, xy: [6.4, 9.0], color: [230, 40, 40]}
  - {id: 10, xy: [8.0, 14.4], color: [40, 200, 60]}
  - {id: 11, xy: [12.5, 9.2], color: [40, 80, 230]}
  - {id: 12, xy: [15.0, 12.0], color: [230, 200, 30]}
  - {id: 13, xy: [18.0, 11.0], color: [200, 40, 200]}
  - {id: 14, xy: [1.0, 3.0], color: [30, 200, 200]}
  - {id: 15, xy: [4.5, 5.8], color: [240, 120, 20]}
  - {id: 16, xy: [8.5, 2.5], color: [120, 40, 200]}
  - {id: 17, xy: [11.0, 4.0], color: [230, 40, 40]}
  - {id: 18, xy: [13.5, 5.8], color: [40, 200, 60]}
  - {id: 19, xy: [17.0, 3.0], color: [40, 80, 230]}
  - {id: 20, xy: [19.4, 0.6], color: [230, 200, 30]}
targets:
  - {kind: poster, position: [6.95, 13.0, 1.5], rpy: [0, 0, 3.14159265], size: [0.8, 1.0]}
  - {kind: chessboard, position: [0.05, 4.0, 1.3], board: [9, 6], square: 0.05, solid: false}
lights:
  - {region: [0, 8.5, 7, 15], level: 1.1}
  - {region: [7, 8.5, 14, 15], level: 0.8}
  - {region: [14, 8.5, 20, 15], level: 1.25}
  - {region: [0, 0, 10, 6.5], level: 0.95}
  - {region: [10, 0, 20, 6.5], level: 0.7}
  - {region: [0, 6.5, 20, 8.5], level: 1.0}
robot:
  start: [1.0, 7.5, 0.0]
  speed: 0.6
  turn_rate: 1.2
  radius: 0.2
  waypoints:
    - [9.5, 7.5]
    - [9.5, 9.8]
    - [11.0, 10.2]
    - [12.8, 12.5]
    - [12.8, 13.7]
    - [9.0, 13.7]
    - [8.2, 10.0]
    - [9.5, 9.4]
    - [9.5, 7.5]
    - [16.5, 7.5]
    - [16.5, 10.5]
    - [18.5, 12.5]
    - [15.5, 13.5]
    - [16.5, 10.0]
    - [16.5, 7.5]
    - [11.5, 7.5]
    - [11.5, 4.5]
    - [14.0, 3.0]
    - [17.5, 4.0]
    - [12.5, 5.5]
    - [11.5, 6.0]
    - [11.5, 7.5]
    - [2.5, 7.5]
    - [2.5, 4.0]
    - [5.0, 2.5]
    - [8.0, 4.0]
    - [2.5, 5.5]
    - [2.5, 7.5]
