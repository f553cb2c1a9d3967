# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.
# Use it with: rgbd-mcl localize ... --config calibration-6dof.yaml
config:
  state: 6dof
  points: 300
  sensor: {depth_sigma_base: 0.0012, depth_sigma_quadratic: 0.000995, map_sigma: 0.00417,
    sigma_color: 0.150665, effective_points: 23.37752}
  motion: {trans_per_m: 0.032779, trans_per_rad: 0.006556, rot_per_rad: 0.032779,
    rot_per_m: 0.013111, trans_floor: 0.001967, rot_floor: 0.001311}
  regeneration_sigma: [0.006556, 0.006556, 0.003278]
  covariance_scale: 0.4928
calibration:
  recording: sim-export-seed0-slip
  frames: 71
  points: 142000
  within_radius: 0.9545
  unexplained: 0.0664
  range_noise:
  - range_m: [0.5, 1]
    points: 2537
    median_distance_m: 0.00626
    model_sigma_m: 0.00443
  - range_m: [1, 1.5]
    points: 50390
    median_distance_m: 0.00638
    model_sigma_m: 0.00458
  - range_m: [1.5, 2]
    points: 32126
    median_distance_m: 0.00717
    model_sigma_m: 0.00507
  - range_m: [2, 2.5]
    points: 18982
    median_distance_m: 0.00811
    model_sigma_m: 0.00618
  - range_m: [2.5, 3]
    points: 15037
    median_distance_m: 0.00917
    model_sigma_m: 0.00775
  - range_m: [3, 4]
    points: 19968
    median_distance_m: 0.01134
    model_sigma_m: 0.01073
  - range_m: [4, 6]
    points: 2960
    median_distance_m: 0.01426
    model_sigma_m: 0.0163
  tempering:
    prior_sigma: [0.03, 0.03, 0.03, 0.03491, 0.03491, 0.03491]
    draws_per_frame: 4
    samples_per_draw: 2000
    effective_points: [0.5, 0.63, 0.794, 1.0, 1.26, 1.587, 2.0, 2.52, 3.175, 4.0,
      5.04, 6.35, 8.0, 10.079, 12.699, 16.0, 20.159, 25.398, 32.0, 40.317, 50.797,
      64.0, 80.635, 101.594, 128.0, 161.27, 203.187, 256.0, 322.54, 406.375, 512.0]
    mean_log_score: [12.102, 12.112, 12.124, 12.139, 12.159, 12.185, 12.218, 12.262,
      12.321, 12.4, 12.509, 12.664, 12.89, 13.233, 13.77, 14.609, 15.791, 16.64, 11.479,
      -61.936, -1472.792, -59378.961, -6645239.901, -2845897023.512, -6556012177380.982,
      -1.2103849022969832e+17, -.inf, -.inf, -.inf, -.inf, -.inf]
    mean_nees: [5.978, 5.965, 5.948, 5.927, 5.899, 5.864, 5.819, 5.759, 5.681, 5.577,
      5.436, 5.242, 4.971, 4.594, 4.105, 3.62, 3.586, 5.698, 21.113, 173.893, 3002.306,
      36879.718, 136288.84, 288864.494, 453729.571, 635656.167, 785362.667, -7.689031970762383e+21,
      -3.3111826798104445e+20, -1.0590680135803469e+29, -5.471257668908707e+37]
    expected_nees: 6
  motion: {step_fit: 0.6556, scale_of_the_configured_noise: 0.6556}
  process_runs:
  - {process_factor: 1.0, log_score_mean: 26.426673994733164, nees_mean: 1.3419510053535804,
    ate_rmse_m: 0.007609845322743902}
  - {process_factor: 1.5, log_score_mean: 25.570235664218842, nees_mean: 1.1951424850408578,
    ate_rmse_m: 0.00836149687569954}
  - {process_factor: 2.0, log_score_mean: 24.317084443168476, nees_mean: 1.9912297491552235,
    ate_rmse_m: 0.011964634242393569}
  - {process_factor: 3.0, log_score_mean: 22.572442479390677, nees_mean: 3.029973803730322,
    ate_rmse_m: 0.018127390909822665}
  runs:
  - {sigma_color: 0.0188, effective_points: 46.755, log_score_mean: 19.306376404700746,
    nees_mean: 21.395156061373797, ate_rmse_m: 0.008701894200822815}
  - {sigma_color: 0.0188, effective_points: 23.378, log_score_mean: 26.426673994733164,
    nees_mean: 1.3419510053535804, ate_rmse_m: 0.007609845322743902}
  - {sigma_color: 0.0188, effective_points: 11.689, log_score_mean: 24.459117605104318,
    nees_mean: 0.4771146331805959, ate_rmse_m: 0.00763457915920273}
  - {sigma_color: 0.0188, effective_points: 5.844, log_score_mean: 21.700150287213436,
    nees_mean: 0.6175716041715752, ate_rmse_m: 0.025846919195365595}
  - {sigma_color: 0.0188, effective_points: 2.922, log_score_mean: 18.845235783757044,
    nees_mean: 1.202066526388423, ate_rmse_m: 0.08557939919414309}
  - {sigma_color: 0.0282, effective_points: 46.755, log_score_mean: 13.1770938961416,
    nees_mean: 35.89427942934448, ate_rmse_m: 0.007843628055385046}
  - {sigma_color: 0.0282, effective_points: 23.378, log_score_mean: 27.03581043457791,
    nees_mean: 1.8981503074190176, ate_rmse_m: 0.006929813850238033}
  - {sigma_color: 0.0282, effective_points: 11.689, log_score_mean: 25.296362533273427,
    nees_mean: 0.5807221784983252, ate_rmse_m: 0.007038990259258814}
  - {sigma_color: 0.0282, effective_points: 5.844, log_score_mean: 22.955473901876086,
    nees_mean: 0.5164652273945253, ate_rmse_m: 0.01258857819819566}
  - {sigma_color: 0.0282, effective_points: 2.922, log_score_mean: 20.13110377070985,
    nees_mean: 0.9010577174508081, ate_rmse_m: 0.06810276663553917}
  - {sigma_color: 0.0377, effective_points: 46.755, log_score_mean: -31.68914146907355,
    nees_mean: 126.6074581507634, ate_rmse_m: 0.0073495247591610045}
  - {sigma_color: 0.0377, effective_points: 23.378, log_score_mean: 27.22700669075377,
    nees_mean: 2.22383292402623, ate_rmse_m: 0.007221385753078052}
  - {sigma_color: 0.0377, effective_points: 11.689, log_score_mean: 25.49543253684059,
    nees_mean: 0.6902853377506019, ate_rmse_m: 0.007145583670902889}
  - {sigma_color: 0.0377, effective_points: 5.844, log_score_mean: 23.18732673740645,
    nees_mean: 0.636873558181117, ate_rmse_m: 0.013076355296176737}
  - {sigma_color: 0.0377, effective_points: 2.922, log_score_mean: 20.138501064788045,
    nees_mean: 0.8291585840823594, ate_rmse_m: 0.058266177844590365}
  search:
    checked: true
    starts:
    - sigma_color: 0.0377
      found_after: [6, 11, 9, 7, null]
      every_start: false
    - sigma_color: 0.0753
      found_after: [7, null]
      every_start: false
    - sigma_color: 0.1507
      found_after: [6, 11, 8, 11, 10, 10, 4, 8, 11, 13]
      every_start: true
    sigma_color: 0.1507
    tracking_runs:
    - {sigma_color: 0.1507, log_score_mean: 27.03518982139415, nees_mean: 2.9570484968049984,
      ate_rmse_m: 0.008095570419148095}
  command: {dataset: sim-export-seed0-slip, map: sim-export-seed0-slip/map.ply, odometry: sim-export-seed0-slip/odometry.txt}
