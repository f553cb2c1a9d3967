# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.
# Use it with: rgbd-mcl localize ... --config calibration-6dof.yaml
config:
  state: 6dof
  points: 300
  sensor: {depth_sigma_base: 0.0012, depth_sigma_quadratic: 0.000995, map_sigma: 0.00417,
    sigma_color: 0.037666, effective_points: 23.37752}
  motion: {trans_per_m: 0.032779, trans_per_rad: 0.006556, rot_per_rad: 0.032779,
    rot_per_m: 0.013111, trans_floor: 0.001967, rot_floor: 0.001311}
  regeneration_sigma: [0.006556, 0.006556, 0.003278]
  covariance_scale: 0.3706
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
      -1.2103849024401918e+17, -.inf, -.inf, -.inf, -.inf, -.inf]
    mean_nees: [5.978, 5.965, 5.948, 5.927, 5.899, 5.864, 5.819, 5.759, 5.681, 5.577,
      5.436, 5.242, 4.971, 4.594, 4.105, 3.62, 3.586, 5.698, 21.113, 173.893, 3002.306,
      36879.718, 136288.84, 288864.494, 453729.571, 635656.167, 785362.667, -7.689031970762383e+21,
      -3.3111826798104445e+20, -1.0590680135803469e+29, -5.471257668908707e+37]
    expected_nees: 6
  motion: {step_fit: 0.6556, scale_of_the_configured_noise: 0.6556}
  process_runs:
  - {process_factor: 1.0, log_score_mean: 26.426673994965594, nees_mean: 1.341951004840463,
    ate_rmse_m: 0.007609845322607027}
  - {process_factor: 1.5, log_score_mean: 25.55125659808614, nees_mean: 1.221869405711907,
    ate_rmse_m: 0.008293193479115224}
  - {process_factor: 2.0, log_score_mean: 24.317084443378743, nees_mean: 1.9912297523167406,
    ate_rmse_m: 0.011964634259725649}
  - {process_factor: 3.0, log_score_mean: 22.572442479202095, nees_mean: 3.029973816159984,
    ate_rmse_m: 0.01812739088969206}
  runs:
  - {sigma_color: 0.0188, effective_points: 46.755, log_score_mean: 19.306376727784752,
    nees_mean: 21.39515538599703, ate_rmse_m: 0.008701894296953049}
  - {sigma_color: 0.0188, effective_points: 23.378, log_score_mean: 26.426673994965594,
    nees_mean: 1.341951004840463, ate_rmse_m: 0.007609845322607027}
  - {sigma_color: 0.0188, effective_points: 11.689, log_score_mean: 24.498305192487308,
    nees_mean: 0.4713042528493881, ate_rmse_m: 0.007454368161291958}
  - {sigma_color: 0.0188, effective_points: 5.844, log_score_mean: 21.70015028715089,
    nees_mean: 0.6175716038153258, ate_rmse_m: 0.025846919205398586}
  - {sigma_color: 0.0188, effective_points: 2.922, log_score_mean: 18.845235783806558,
    nees_mean: 1.2020665262997252, ate_rmse_m: 0.08557939919271887}
  - {sigma_color: 0.0282, effective_points: 46.755, log_score_mean: 13.177093896070865,
    nees_mean: 35.8942794294034, ate_rmse_m: 0.007843628055426903}
  - {sigma_color: 0.0282, effective_points: 23.378, log_score_mean: 27.0358104671161,
    nees_mean: 1.898150244232971, ate_rmse_m: 0.006929813861409985}
  - {sigma_color: 0.0282, effective_points: 11.689, log_score_mean: 25.296362535604462,
    nees_mean: 0.5807221785841297, ate_rmse_m: 0.007038990307366823}
  - {sigma_color: 0.0282, effective_points: 5.844, log_score_mean: 22.95547389441575,
    nees_mean: 0.5164652396073978, ate_rmse_m: 0.012588578305920195}
  - {sigma_color: 0.0282, effective_points: 2.922, log_score_mean: 20.13110377055158,
    nees_mean: 0.9010577177115331, ate_rmse_m: 0.06810276664581176}
  - {sigma_color: 0.0377, effective_points: 46.755, log_score_mean: -31.689141471165616,
    nees_mean: 126.60745815605495, ate_rmse_m: 0.007349524757795248}
  - {sigma_color: 0.0377, effective_points: 23.378, log_score_mean: 27.22700674570966,
    nees_mean: 2.2238327380901115, ate_rmse_m: 0.007221385597083485}
  - {sigma_color: 0.0377, effective_points: 11.689, log_score_mean: 25.4954325101296,
    nees_mean: 0.6902852978422238, ate_rmse_m: 0.007145583677745294}
  - {sigma_color: 0.0377, effective_points: 5.844, log_score_mean: 23.187326738225185,
    nees_mean: 0.636873559516886, ate_rmse_m: 0.013076355290978505}
  - {sigma_color: 0.0377, effective_points: 2.922, log_score_mean: 20.138501064302062,
    nees_mean: 0.8291585844925295, ate_rmse_m: 0.05826617784887164}
  command: {dataset: sim-export-seed0-slip, map: sim-export-seed0-slip/map.ply, odometry: sim-export-seed0-slip/odometry.txt}
