"""Lightning modules, data modules and callbacks for the predictors."""
