# GenMapping node parameters, ROS 2 params-file form. Every parameter with its default, set up
# for the nuScenes rig's six cameras on raw topics. Nested maps flatten to dotted names
# (grid: resolution: -> grid.resolution), as rclcpp does.
#
#   genmapping_node --ros-args --params-file params/genmapping.yaml
#
# The table of parameters is in params/README.md.
genmapping_node:
  ros__parameters:
    cameras: [cam_front_left, cam_front, cam_front_right, cam_back_left, cam_back, cam_back_right]
    image_transport: raw            # raw | compressed (subscribes <topics.image>/compressed)
    topics:
      image: "/{camera}/image_raw"  # {camera} is replaced by each name in `cameras`
      camera_info: "/{camera}/camera_info"
      gps: /gps/fix
    frames:
      base_link: base_link
      heading: map                  # ENU frame; without base_link in it, the GPS course is used
    rig_file: ""                    # fallback extrinsics for cameras TF has none for ("" = none)
    grid:
      range_x: [-30.0, 30.0]        # metres, [min, max)
      range_y: [-15.0, 15.0]
      resolution: 0.15              # metres per cell -> 400 x 200
    ipm:
      plane_height: 0.0             # ground plane z in base_link, metres
      decode_pixels_per_cell: 2.0   # JPEGs decode at the smallest DCT scale keeping this at the far corner
    osm:
      # Sources of the prior, asked in this order; all off by default. A source answers only
      # inside its coverage (the extract's bounds, the tiles in the folder).
      map_file: ""                  # .osm.pbf or .osm, e.g. params/osm/helsinki.osm.pbf
      tiles_dir: ""                 # <dir>/<z>/<x>/<y>.osm as `genmapping osm-tiles` writes
      overpass_url: ""              # e.g. https://overpass-api.de/api/interpreter (opt-in)
      allow_http: false             # plain http to a non-loopback overpass_url
      cache_dir: ""                 # "" = $XDG_CACHE_HOME/genmapping (~/.cache/genmapping)
      zoom: 15                      # slippy tile zoom, 12..17
      timeout: 30.0                 # seconds per Overpass request
      prefetch_ahead: 300.0         # metres ahead of the car fetched before it gets there
      highways: [motorway, trunk, primary, secondary, tertiary, unclassified, residential,
                 living_street, service, road, motorway_link, trunk_link, primary_link,
                 secondary_link, tertiary_link]
      thickness_cells: 5
    heading:
      min_course_distance: 2.0      # metres between fixes before their course is the heading
    sync:
      slop: 0.1                     # seconds
      camera_timeout: 3.0           # seconds
    model:
      config: lite                  # lite | paper
      weights: ""                   # "" = the embedded lite weights
    publish:
      debug_ipm: true
      debug_osm_prior: true         # ~/debug/osm_prior, with an OSM source
    limits:
      max_image_pixels: 67108864    # 8192 x 8192; larger images are refused from their header
    dds:
      interfaces: []                # [] = all interfaces; tests use [lo]
    use_sim_time: false
