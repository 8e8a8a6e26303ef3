# Every algorithm parameter of suture_perception, with its default value.
# Schema (types, ranges, descriptions): suture_perception/params.py.
# Loadable as a ROS 2 parameter file: ros2 run ... --ros-args --params-file this.yaml
suture_perception:
  ros__parameters:
    binarize: {}
    contour:
      max_iterations: 50
    ccic:
      eta_1: 8
      p_1: 20.0
      p_2: 0.05
      p_3: 100.0
      roi_size: 200
    keypoints:
      eta_2: 25
      roi_size: 40
    ipdic: {}
    reconstruction: {}
    node: {}
