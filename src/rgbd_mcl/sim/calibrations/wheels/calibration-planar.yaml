# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.
# Use it with: rgbd-mcl localize ... --config calibration-planar.yaml
config:
  state: planar
  points: 300
  sensor: {depth_sigma_base: 0.0012, depth_sigma_quadratic: 0.000995, map_sigma: 0.00417,
    sigma_color: 0.301329, effective_points: 39.147829}
  motion: {trans_per_m: 0.012177, trans_per_rad: 0.002435, rot_per_rad: 0.012177,
    rot_per_m: 0.004871, trans_floor: 0.000731, rot_floor: 0.000487}
  regeneration_sigma: [0.002435, 0.002435, 0.001218]
  covariance_scale: 0.6525
calibration:
  recording: sim-export-seed0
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
    prior_sigma: [0.03, 0.03, 0.03491]
    draws_per_frame: 4
    samples_per_draw: 2000
    effective_points: [0.5, 0.63, 0.794, 1.0, 1.26, 1.587, 2.0, 2.52, 3.175, 4.0,
      5.04, 6.35, 8.0, 10.079, 12.699, 16.0, 20.159, 25.398, 32.0, 40.317, 50.797,
      64.0, 80.635, 101.594, 128.0, 161.27, 203.187, 256.0, 322.54, 406.375, 512.0]
    mean_log_score: [6.247, 6.261, 6.279, 6.303, 6.332, 6.37, 6.418, 6.48, 6.559,
      6.663, 6.799, 6.98, 7.223, 7.555, 8.012, 8.632, 9.43, 10.346, 11.217, 11.783,
      10.829, -6.625, -372.185, -10324.705, -237289.98, -7623653.842, -595334981.149,
      -169551520598.158, -330658814451727.5, -9.272875694094922e+18, -.inf]
    mean_nees: [2.775, 2.757, 2.734, 2.705, 2.67, 2.625, 2.568, 2.498, 2.409, 2.299,
      2.161, 1.992, 1.789, 1.552, 1.297, 1.054, 0.863, 0.766, 0.843, 1.421, 4.938,
      41.464, 774.335, 4216.319, 16174.621, 42212.928, 114166.848, 190932.01, 279480.324,
      413883.862, 535236.287]
    expected_nees: 3
  motion: {step_fit: 0.1624, scale_of_the_configured_noise: 0.2435}
  process_runs:
  - {process_factor: 1.0, log_score_mean: 11.370502639749848, nees_mean: 8.94021884651477,
    ate_rmse_m: 0.0051396850141819115}
  - {process_factor: 1.5, log_score_mean: 14.476027218171968, nees_mean: 1.75433197895903,
    ate_rmse_m: 0.0032868403350289673}
  - {process_factor: 2.0, log_score_mean: 14.455815407493905, nees_mean: 1.0574314950849677,
    ate_rmse_m: 0.003289177447584954}
  - {process_factor: 3.0, log_score_mean: 14.208842566388416, nees_mean: 0.5251885050905462,
    ate_rmse_m: 0.003020320932854189}
  runs:
  - {sigma_color: 0.0188, effective_points: 78.296, log_score_mean: 14.789448424635326,
    nees_mean: 2.5464477179136438, ate_rmse_m: 0.0035036964735144062}
  - {sigma_color: 0.0188, effective_points: 39.148, log_score_mean: 14.476027218171968,
    nees_mean: 1.75433197895903, ate_rmse_m: 0.0032868403350289673}
  - {sigma_color: 0.0188, effective_points: 19.574, log_score_mean: 13.335853372988339,
    nees_mean: 2.7601661381122264, ate_rmse_m: 0.004228692644317122}
  - {sigma_color: 0.0188, effective_points: 9.787, log_score_mean: 12.552641188050472,
    nees_mean: 2.4428792724121378, ate_rmse_m: 0.005202896015402691}
  - {sigma_color: 0.0188, effective_points: 4.893, log_score_mean: 11.66256832464818,
    nees_mean: 2.607787100808484, ate_rmse_m: 0.00583893300487852}
  - {sigma_color: 0.0282, effective_points: 78.296, log_score_mean: 14.074623260196924,
    nees_mean: 4.480099132424664, ate_rmse_m: 0.0034065123801796313}
  - {sigma_color: 0.0282, effective_points: 39.148, log_score_mean: 14.697971330577406,
    nees_mean: 1.7439538203026075, ate_rmse_m: 0.0032057309038289244}
  - {sigma_color: 0.0282, effective_points: 19.574, log_score_mean: 13.888771854719945,
    nees_mean: 1.9017964096384845, ate_rmse_m: 0.003582611709906095}
  - {sigma_color: 0.0282, effective_points: 9.787, log_score_mean: 12.59986709254166,
    nees_mean: 2.958942813513082, ate_rmse_m: 0.004892360601248608}
  - {sigma_color: 0.0282, effective_points: 4.893, log_score_mean: 11.924805763369296,
    nees_mean: 2.6278304773007015, ate_rmse_m: 0.005014077204242838}
  - {sigma_color: 0.0377, effective_points: 78.296, log_score_mean: 11.984827499207178,
    nees_mean: 8.86764473288463, ate_rmse_m: 0.003316643922418654}
  - {sigma_color: 0.0377, effective_points: 39.148, log_score_mean: 14.793238724375644,
    nees_mean: 1.7594634974359908, ate_rmse_m: 0.0032578998676228146}
  - {sigma_color: 0.0377, effective_points: 19.574, log_score_mean: 14.02267947617886,
    nees_mean: 1.8249841385639725, ate_rmse_m: 0.003667173838969619}
  - {sigma_color: 0.0377, effective_points: 9.787, log_score_mean: 13.082792960956642,
    nees_mean: 2.1997561325438406, ate_rmse_m: 0.004488724954501599}
  - {sigma_color: 0.0377, effective_points: 4.893, log_score_mean: 12.219091636931873,
    nees_mean: 2.1648453365184808, ate_rmse_m: 0.004979931635937639}
  search:
    checked: true
    starts:
    - sigma_color: 0.0377
      found_after: [6, 9, 10, null]
      every_start: false
    - sigma_color: 0.0753
      found_after: [5, 13, 9, null]
      every_start: false
    - sigma_color: 0.1507
      found_after: [1, 7, 7, 11, null]
      every_start: false
    - sigma_color: 0.3013
      found_after: [8, 9, 7, 12, 10, 10, 7, 9, 8, 11]
      every_start: true
    sigma_color: 0.3013
    tracking_runs:
    - {sigma_color: 0.3013, log_score_mean: 14.646462257412844, nees_mean: 1.9576338817245447,
      ate_rmse_m: 0.003785478889681008}
  command: {dataset: sim-export-seed0, map: sim-export-seed0/map.ply, odometry: sim-export-seed0/odometry.txt}
