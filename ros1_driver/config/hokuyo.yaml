# Hokuyo URG-04LX on the Jaguar's serial bridge (loaded into the hokuyo node's namespace).
frame_id: laser
mode: MD                 # MD streaming (10 Hz) or GD polling
cluster: 1
scan_timeout: 1.0        # s without a valid scan: reconnect
laser_x: 0.0             # m, laser position on base_link
laser_y: 0.0
laser_z: 0.4
