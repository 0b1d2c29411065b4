"""fgnlos.graph"""
