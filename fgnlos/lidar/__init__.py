"""fgnlos.lidar"""
