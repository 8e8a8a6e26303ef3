"""Suture thread detection and 3D reconstruction (CCIC + IPdIC) for ROS 2.

Pure core modules (numpy + OpenCV only): ``params``, ``calibration``, ``binarize``,
``contour``, ``ccic``, ``keypoints``, ``virtual_points``, ``ipdic``, ``reconstruction``,
``baseline``, ``detect``. Adapters: ``ros_conversions``, ``sync``, ``node``, ``cli``,
``bag``, ``synth``, ``overlay``, ``ros_env``.
"""

__version__ = "0.1.0"
