# GenMapping node parameters with the OSM prior fetched online: tiles around the vehicle come
# from the Overpass API (data © OpenStreetMap contributors, ODbL) and are kept in the disk
# cache, so a tile fetched once is served from the cache after a restart, offline too.
# Everything else is as in genmapping.yaml; give both files, this one last:
#
#   genmapping_node --ros-args --params-file params/genmapping.yaml \
#       --params-file params/genmapping_online.yaml
#
# The public Overpass servers have a usage policy (a few requests a minute, an identifying
# User-Agent, which the node sends); a fleet runs its own server or a tile folder instead.
genmapping_node:
  ros__parameters:
    osm:
      overpass_url: https://overpass-api.de/api/interpreter
      cache_dir: ""                 # "" = $XDG_CACHE_HOME/genmapping (~/.cache/genmapping)
      timeout: 30.0                 # seconds per request
      prefetch_ahead: 300.0         # metres ahead of the car
