# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.
# Use it with: rgbd-mcl localize ... --config calibration-6dof.yaml
config:
  state: 6dof
  points: 300
  sensor: {depth_sigma_base: 0.0012, depth_sigma_quadratic: 0.000995, map_sigma: 0.00417,
    sigma_color: 0.150665, effective_points: 23.37752}
  motion: {trans_per_m: 0.01148, trans_per_rad: 0.002296, rot_per_rad: 0.01148, rot_per_m: 0.004592,
    trans_floor: 0.000689, rot_floor: 0.000459}
  regeneration_sigma: [0.002296, 0.002296, 0.001148]
  covariance_scale: 0.7952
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
  motion: {step_fit: 0.1148, scale_of_the_configured_noise: 0.2296}
  process_runs:
  - {process_factor: 1.0, log_score_mean: 23.340550272555227, nees_mean: 17.332624846690724,
    ate_rmse_m: 0.007541647607836712}
  - {process_factor: 1.5, log_score_mean: 27.262089727883758, nees_mean: 7.636020018155854,
    ate_rmse_m: 0.0065039216485010785}
  - {process_factor: 2.0, log_score_mean: 29.072075002361643, nees_mean: 2.5716059480447817,
    ate_rmse_m: 0.00456189428377998}
  - {process_factor: 3.0, log_score_mean: 28.49098251445315, nees_mean: 1.472889655422784,
    ate_rmse_m: 0.004857664881923825}
  runs:
  - {sigma_color: 0.0188, effective_points: 46.755, log_score_mean: 28.720460919825115,
    nees_mean: 6.297260006298994, ate_rmse_m: 0.006143090804342043}
  - {sigma_color: 0.0188, effective_points: 23.378, log_score_mean: 29.072075002361643,
    nees_mean: 2.5716059480447817, ate_rmse_m: 0.00456189428377998}
  - {sigma_color: 0.0188, effective_points: 11.689, log_score_mean: 27.343612323230584,
    nees_mean: 2.5103924257128636, ate_rmse_m: 0.00527382160145067}
  - {sigma_color: 0.0188, effective_points: 5.844, log_score_mean: 25.193350701260435,
    nees_mean: 2.3868350937501392, ate_rmse_m: 0.007151861504396844}
  - {sigma_color: 0.0188, effective_points: 2.922, log_score_mean: 22.299399235903955,
    nees_mean: 1.7284721012379782, ate_rmse_m: 0.0077287612749299735}
  - {sigma_color: 0.0282, effective_points: 46.755, log_score_mean: 27.459944342144013,
    nees_mean: 9.689500648420058, ate_rmse_m: 0.007405745461583043}
  - {sigma_color: 0.0282, effective_points: 23.378, log_score_mean: 28.45955990395456,
    nees_mean: 4.83324159625542, ate_rmse_m: 0.00723075598347781}
  - {sigma_color: 0.0282, effective_points: 11.689, log_score_mean: 27.772961915505842,
    nees_mean: 2.5418077903559086, ate_rmse_m: 0.004841974552097539}
  - {sigma_color: 0.0282, effective_points: 5.844, log_score_mean: 25.99816993407351,
    nees_mean: 2.0855910620575933, ate_rmse_m: 0.005328581320015644}
  - {sigma_color: 0.0282, effective_points: 2.922, log_score_mean: 23.014860434534945,
    nees_mean: 2.5370225862436664, ate_rmse_m: 0.008262956670294998}
  - {sigma_color: 0.0377, effective_points: 46.755, log_score_mean: 25.508772975484447,
    nees_mean: 14.173568824318405, ate_rmse_m: 0.007842117709368296}
  - {sigma_color: 0.0377, effective_points: 23.378, log_score_mean: 28.84643411135971,
    nees_mean: 4.240180896532748, ate_rmse_m: 0.006818187783920663}
  - {sigma_color: 0.0377, effective_points: 11.689, log_score_mean: 28.25126241016468,
    nees_mean: 2.3725958515582155, ate_rmse_m: 0.004289577702241536}
  - {sigma_color: 0.0377, effective_points: 5.844, log_score_mean: 25.707821424223773,
    nees_mean: 3.2385248289514283, ate_rmse_m: 0.007311544442639331}
  - {sigma_color: 0.0377, effective_points: 2.922, log_score_mean: 23.273465936362133,
    nees_mean: 3.900749980632806, ate_rmse_m: 0.010108139043627912}
  search:
    checked: true
    starts:
    - sigma_color: 0.0188
      found_after: [5, 12, 10, null]
      every_start: false
    - sigma_color: 0.0377
      found_after: [6, 11, 10, 11, 10, 9, 8, 9, 10, null]
      every_start: false
    - sigma_color: 0.0753
      found_after: [8, 11, 4, 11, 9, 9, 7, 8, 7, null]
      every_start: false
    - sigma_color: 0.1507
      found_after: [5, 10, 5, 13, 6, 9, 7, 8, 11, 11]
      every_start: true
    sigma_color: 0.1507
    tracking_runs:
    - {sigma_color: 0.1507, log_score_mean: 28.722452353290407, nees_mean: 4.7710204947295995,
      ate_rmse_m: 0.006485299286513223}
  command: {dataset: sim-export-seed0, map: sim-export-seed0/map.ply, odometry: sim-export-seed0/odometry.txt}
