"""fgnlos.sim"""
