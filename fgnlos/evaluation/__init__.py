"""fgnlos.evaluation"""
