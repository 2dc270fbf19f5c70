# Facade: a 12 m x 7 m house front facing -x at x = 10, windows of several sizes, and people-sized
# figures in front of it (drone fly-by scenario). The facade is solid for range sensors.
name: facade
ceiling_height: 30.0
ambient: 1.0
floor: {color: [110, 140, 90], texture: carpet, texture_scale: 1.0}
ceiling: {color: [170, 200, 235]}
targets:
  - kind: facade
    position: [10.0, 0.0, 3.5]
    rpy: [0, 0, 3.14159265]
    size: [12.0, 7.0]
    color: [190, 110, 80]
    texture: brick
    texture_scale: 0.3
    windows:
      - {center: [-4.5, 1.5], size: [1.2, 1.4]}
      - {center: [-1.5, 1.5], size: [1.0, 1.0]}
      - {center: [1.5, 1.5], size: [1.6, 1.2]}
      - {center: [4.5, 1.5], size: [0.8, 1.4]}
      - {center: [-4.5, -1.8], size: [1.4, 1.8]}
      - {center: [1.0, -1.8], size: [2.2, 1.5]}
      - {center: [4.5, -2.0], size: [0.9, 0.9]}
boxes:
  - {center: [8.0, -3.0], size: [0.35, 0.5], height: 1.75, kind: person, color: [40, 60, 160], texture: plain}
  - {center: [7.5, 1.0], size: [0.35, 0.5], height: 1.68, kind: person, color: [180, 40, 40], texture: plain}
  - {center: [8.5, 4.0], size: [0.35, 0.5], height: 1.82, kind: person, color: [60, 140, 60], texture: plain}
