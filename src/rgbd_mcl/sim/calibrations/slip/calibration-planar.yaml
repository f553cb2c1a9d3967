# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.
# Use it with: rgbd-mcl localize ... --config calibration-planar.yaml
config:
  state: planar
  points: 300
  sensor: {depth_sigma_base: 0.0012, depth_sigma_quadratic: 0.000995, map_sigma: 0.00417,
    sigma_color: 0.225997, effective_points: 39.147829}
  motion: {trans_per_m: 0.046356, trans_per_rad: 0.009271, rot_per_rad: 0.046356,
    rot_per_m: 0.018542, trans_floor: 0.002781, rot_floor: 0.001854}
  regeneration_sigma: [0.009271, 0.009271, 0.004636]
  covariance_scale: 0.758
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
  motion: {step_fit: 0.9271, scale_of_the_configured_noise: 0.9271}
  process_runs:
  - {process_factor: 1.0, log_score_mean: 13.260109485206193, nees_mean: 0.7188645795745862,
    ate_rmse_m: 0.004678266835848488}
  - {process_factor: 1.5, log_score_mean: 12.938889806649769, nees_mean: 0.6292089743427491,
    ate_rmse_m: 0.004930161799521636}
  - {process_factor: 2.0, log_score_mean: 12.665275747463713, nees_mean: 0.6719496713876003,
    ate_rmse_m: 0.00579588258949911}
  - {process_factor: 3.0, log_score_mean: 12.212810260537847, nees_mean: 0.8669278800997673,
    ate_rmse_m: 0.007269696955966503}
  runs:
  - {sigma_color: 0.0188, effective_points: 78.296, log_score_mean: 9.066026529993747,
    nees_mean: 11.733892729232192, ate_rmse_m: 0.005102975887753339}
  - {sigma_color: 0.0188, effective_points: 39.148, log_score_mean: 13.260109485206193,
    nees_mean: 0.7188645795745862, ate_rmse_m: 0.004678266835848488}
  - {sigma_color: 0.0188, effective_points: 19.574, log_score_mean: 12.17003356701326,
    nees_mean: 0.34540771426509503, ate_rmse_m: 0.005691040187242879}
  - {sigma_color: 0.0188, effective_points: 9.787, log_score_mean: 11.01579306152508,
    nees_mean: 0.28316629807413163, ate_rmse_m: 0.007778739408105531}
  - {sigma_color: 0.0188, effective_points: 4.893, log_score_mean: 9.9177051122523,
    nees_mean: 0.26019979372170354, ate_rmse_m: 0.014214390610014655}
  - {sigma_color: 0.0282, effective_points: 78.296, log_score_mean: -1.9551762077577215,
    nees_mean: 34.95438892300844, ate_rmse_m: 0.004502451731783582}
  - {sigma_color: 0.0282, effective_points: 39.148, log_score_mean: 13.499940556881883,
    nees_mean: 1.0926297598416692, ate_rmse_m: 0.004631330943043771}
  - {sigma_color: 0.0282, effective_points: 19.574, log_score_mean: 12.505808474775197,
    nees_mean: 0.4315280901989898, ate_rmse_m: 0.005246065616169593}
  - {sigma_color: 0.0282, effective_points: 9.787, log_score_mean: 11.406622029560685,
    nees_mean: 0.25874822788212515, ate_rmse_m: 0.006065520702428048}
  - {sigma_color: 0.0282, effective_points: 4.893, log_score_mean: 10.312393971096308,
    nees_mean: 0.1900577000956738, ate_rmse_m: 0.009556646334248516}
  - {sigma_color: 0.0377, effective_points: 78.296, log_score_mean: -9.367566513531573,
    nees_mean: 50.09245114456274, ate_rmse_m: 0.0053538774358465125}
  - {sigma_color: 0.0377, effective_points: 39.148, log_score_mean: 13.470045054203489,
    nees_mean: 1.51308847419459, ate_rmse_m: 0.004600398613386559}
  - {sigma_color: 0.0377, effective_points: 19.574, log_score_mean: 12.734721156210469,
    nees_mean: 0.3958814375860073, ate_rmse_m: 0.004374752462643605}
  - {sigma_color: 0.0377, effective_points: 9.787, log_score_mean: 11.53464396688782,
    nees_mean: 0.3104436758327368, ate_rmse_m: 0.006631460867769874}
  - {sigma_color: 0.0377, effective_points: 4.893, log_score_mean: 10.466771883272486,
    nees_mean: 0.24747438602390026, ate_rmse_m: 0.00968302844643499}
  search:
    checked: true
    starts:
    - sigma_color: 0.0282
      found_after: [7, 13, 8, null]
      every_start: false
    - sigma_color: 0.0565
      found_after: [6, 11, 7, null]
      every_start: false
    - sigma_color: 0.113
      found_after: [2, 9, 7, 11, null]
      every_start: false
    - sigma_color: 0.226
      found_after: [3, 8, 7, 10, 9, 7, 7, 7, 10, 9]
      every_start: true
    sigma_color: 0.226
    tracking_runs:
    - {sigma_color: 0.226, log_score_mean: 13.032088726797353, nees_mean: 2.2741326875453756,
      ate_rmse_m: 0.006394078022716536}
  command: {dataset: sim-export-seed0-slip, map: sim-export-seed0-slip/map.ply, odometry: sim-export-seed0-slip/odometry.txt}
