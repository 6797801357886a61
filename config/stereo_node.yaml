# Parameters of lrcr_ros stereo_node (docs/node.md lists each one with its range).
#   python -m lrcr_ros stereo_node --ros-args --params-file config/stereo_node.yaml
#   ros2 run lrcr_ros stereo_node --ros-args --params-file $(ros2 pkg prefix lrcr_ros)/share/lrcr_ros/config/stereo_node.yaml
# "/**" applies to the node whatever its name and namespace (launch files may rename it).
/**:
  ros__parameters:
    # model: a preset name (default; fast: about 0.3 s a VGA pair; accurate: about 1.7 s; mccnn_wta, ...), a preset
    # .yaml file or a .pt checkpoint
    model: default
    device: cpu                 # cpu, cuda or cuda:N
    max_disparity: 0            # 16..512 input px; 0: the model's range (default, fast and WTA presets take any range)
    threads: 0                  # torch CPU threads; 0: torch's default
    precision: auto             # cost network features: auto (bfloat16 on AVX-512 BF16 CPUs / bf16 GPUs), float32, bfloat16, int8 (CPU)
    input_scale: 1.0            # 0.1..1: downscale the inputs before inference (outputs stay at input size)
    warm_up_size: "640x480"     # WxH run once before subscribing: your camera's, so the first frame is not slower

    # inputs
    input_qos: sensor_data      # sensor_data (best effort, matches any publisher) or reliable
    image_transport: raw        # raw (sensor_msgs/Image) or compressed (CompressedImage on <image topic>/compressed)
    use_camera_info: true       # each pair waits for the camera_infos of its stamp; false: f = t = 0, no depth
    rectify: false              # true: subscribe left/image_raw, right/image_raw and rectify them by camera_info
    approximate_sync: false     # false: left/right/camera_info stamps must be equal
    approximate_sync_tolerance_seconds: 0.01
    queue_size: 5               # messages kept per input while waiting for partners

    # outputs (publishers are reliable, keep-last output_qos_depth)
    output_qos_depth: 2
    publish:
      attention: true           # attention (32FC1 in [0, 1])
      right: false              # right/disparity, right/attention
      depth: false              # depth (32FC1 metres)
      points2: false            # points2 (PointCloud2 xyz + intensity)

    # live parameters (take effect on the next pair); left out here, they default to the model preset's
    # steps: 4                  # 0..32; 0 skips the recurrent refinement (the input volume read out)
    # postprocess:
    #   subpixel: true
    #   lr_check: false
    #   lr_threshold: 1.0
    #   lr_fill: background       # or weighted_median
    #   attention_fill: 0.0       # 0..0.99, 0 off; 0.5 in default and fast: attention above it is refilled too
    #   error_refill: 0.0         # 0..0.99, 0 off: the LRCR's output refilled where its learned error map exceeds it
    #   full_res_step: false      # true in fast
    #   median: true
    #   bilateral: true
    #   weighted_median: false    # true in default and fast, at depth edges only:
    #   weighted_median_edge: 0.0 # 0..16 px; 1.0 in default and fast: only pixels whose 3x3 disparity range exceeds it
    points2_attention_threshold: 0.5

    diagnostics_period: 1.0     # seconds between /diagnostics messages
    silent_input_timeout: 5.0   # warn when an input has been silent this long
