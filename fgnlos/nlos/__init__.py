"""fgnlos.nlos"""
