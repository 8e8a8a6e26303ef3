# Every algorithm parameter of suture_perception, with its default value.
# Schema (types, ranges, descriptions): suture_perception/params/schema.py.
# Loadable as a ROS 2 parameter file: ros2 run ... --ros-args --params-file this.yaml
# Keyed /** so that it applies to the node under any name and namespace (-r __ns:=/stereo, launch namespace).
/**:
  ros__parameters:
    binarize:
      channel: auto
      auto_margin: 1.2
      auto_clip_gap: 0.1
      polarity: dark
      kernel_px: 15
      eps: 8.0
      threshold_frac: 0.7
      peak_pixels: 40
      min_contrast: 0.1
      floor_frac: 0.5
      retry_floor_frac: 0.25
      local_px: 31
      min_peak: 0.3
      band_margin: 16
      outline_density: 0.02
      max_hole_area: 40.0
      max_hole_width: 3.0
      min_blob_area: 12.0
      max_mask_share: 0.3
      hysteresis: 1.0
      plain_hysteresis: 0.6
      plain_level: 0.2
      plain_margin: 3.0
      plain_quantile: 0.99
      retry_hysteresis: 0.75
      rescue_hysteresis: 0.4
      rescue_min_ridge: 0.99
      haze_percentile: 0.1
      haze_max_range: 0.5
      haze_min_peak: 0.65
      haze_min_snr: 8.0
    contour:
      max_iterations: 50
      upsample: 2
      min_outline: 8
    ccic:
      eta_1: 8
      p_1: 10.0
      p_2: 0.02
      p_3: 200.0
      p_4: 5.0
      roi_size: 200
      retry_roi_size: 400
      max_hypotheses: 4
      max_d1: 30.0
      min_tip_angle: 60.0
      piece_tips: 4
      tip_offset: 0.5
      fibre_ratio: 0.5
      body_width_px: 0.0
      fibre_reach: 8.0
      exit_widths: 2.0
    keypoints:
      eta_2: 25
      roi_size: 160
      max_width_ratio: 2.5
      on_edge_direction: tangent
      profile_refine: true
      nearer_ratio: 0.5
      bridge_widths: 4.0
      bridge_angle: 30.0
      bridge_end_angle: 120.0
      bridge_width_ratio: 1.6
      bridge_max_ends: 4
      bridge_tip_pieces: 3
      trace_bridge_widths: 14.0
    ipdic:
      vp_depth_min: 0.1
      vp_depth_max: 0.4
      vp_refit_factor: 1.5
      vp_depth_layers: 4
      vp_grid_step_px: 24.0
      vp_margin_px: 2.0
      vp_max_grid_points: 100000
      matcher: ipdic
      variant: epipolar
      triangle_k: 12
      triangle_plane: anchor
      interpolate_depth: true
      min_triangle_shape: 0.05
      update_distance_px: 1.0
      max_epipolar_px: 3.0
      snap_radius_widths: 2.0
      pale_core_widths: 2.5
      max_chord_widths: 6.0
      subpixel_min_sine: 0.15
      far_end_share: 0.3
      min_crossing_angle: 5.0
      past_grasp_widths: 20.0
      search_window_px: 160
      search_step_px: 80.0
      max_windows: 12
      window_level_frac: 0.5
      tip_epipolar_px: 10.0
      image_edge_px: 2.5
      corr_arc_px: 300.0
      corr_min_arc_share: 0.3
      corr_samples: 64
      min_correlation: 0.8
      min_correlation_beyond: 0.95
      snap_tip: true
      tip_crossing_angle: 30.0
      retry_outline_ratio: 0.6
    scale:
      max_width_px: 12.0
      target_width_px: 6.0
      wide_kernels: 4
    reconstruction:
      max_reprojection_error_px: 3.0
      smoothing: depth_spline
      disparity_noise_px: 0.5
      across_noise_px: 0.3
      outlier_sigma: 4.0
      min_keypoint_spacing_px: 1.0
      sample_spacing_m: 0.0005
      depth_fit: true
      depth_fit_max_disparity_px: 60.0
      depth_fit_iterations: 4
      depth_fit_spacing_widths: 2.0
      depth_fit_max_samples: 150
      depth_fit_beyond_widths: 20.0
      depth_fit_max_turn_deg: 60.0
      depth_fit_min_sine: 0.3
      depth_fit_gcv_gamma: 1.4
      pose_z: towards_camera
    verify:
      min_confidence: 0.7
      mask_level: 0.4
      tolerance_px: 1.5
      end_widths: 4.0
      bend_arc_mm: 1.5
      patch_widths: 4.0
      patch_search_px: 4.0
      patch_noise: 0.0
      gap_epipolar_deg: 15.0
      gap_max_slope: 1.0
      grasp_tolerance_m: 0.002
      grasp_tolerance_share: 0.02
      click_error_px: 75.0
      right_on_thread_fail: 0.8
      right_on_thread_pass: 1.0
      right_distance_fail: 0.8
      right_distance_pass: 0.2
      left_on_thread_fail: 0.9
      left_on_thread_pass: 1.0
      grasp_end_fail: 0.0
      grasp_end_pass: 1.0
      gap_measured_fail: 0.0
      gap_measured_pass: 1.0
      depth_interpolated_fail: 1.0
      depth_interpolated_pass: 1.0
      tip_correlation_fail: 0.8
      tip_correlation_pass: 0.9
      bend_fail: 170.0
      bend_pass: 130.0
      grasp_depth_fail: 100.0
      grasp_depth_pass: 50.0
      grasp_patch_fail: 0.7
      grasp_patch_pass: 0.3
      grasp_patch_span_fail: 0.0
      grasp_patch_span_pass: 0.0
      grasp_click_fail: 6.0
      grasp_click_pass: 2.0
      grasp_resolution_fail: 1.5
      grasp_resolution_pass: 0.75
      click_distance_fail: 1.2
      click_distance_pass: 1.0
    calibration:
      translation_unit: auto
    node:
      sync_slop: 0.02
      sync_queue_size: 10
      work_queue_size: 2
      pair_buffer_size: 10
      click_timeout: 10.0
      click_stamp_tolerance: 0.5
      tracking: false
      lost_after: 3
      track_max_jump_px: 25.0
      track_max_length_change: 0.08
      track_drop_px: 160.0
      track_hidden_widths: 12.0
      track_prior_tolerance_m: 0.001
      track_grasp_lead_px: 20.0
      track_arc_smooth_m: 0.004
      mouse_click_topic: ""
      left_camera_info_url: ""
      right_camera_info_url: ""
      diagnostics_period: 1.0
      input_rectified: false
      image_transport: raw
      output_durability: volatile
      stream_timeout: 1.0
      max_future_stamp: 5.0
      malloc_mmap_threshold: 0

# The operator console (suture_perception_console, in any namespace); schema: params.CONSOLE_SCHEMA.
/**/suture_perception_console:
  ros__parameters:
    console:
      host: 127.0.0.1
      port: 8088
      node: /suture_perception
      max_rate: 15.0
      max_width: 1280
      jpeg_quality: 80
      double_click_s: 0.4
      double_click_px: 8.0
      camera_timeout: 2.0
      node_timeout: 5.0
