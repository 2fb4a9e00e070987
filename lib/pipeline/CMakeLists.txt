mshape_library(pipeline TORCH
  SOURCES distributed.cpp objective.cpp trainer.cpp
          model_file.cpp predictor.cpp synthetic_set.cpp evaluate.cpp
          distribution_predictor.cpp evaluator.cpp eval_report.cpp paper_figures.cpp
          eval_common.cpp eval_synthetic.cpp eval_ssp3d.cpp eval_pw3d.cpp
  DEPS mshape::core mshape::io mshape::geometry mshape::body mshape::synth mshape::model mshape::eval
       mshape::data mshape::render mshape::proxy mshape::refine)
# Multi-process training needs c10d's Gloo (cmake/torch_features.cmake).
include(${PROJECT_SOURCE_DIR}/cmake/torch_features.cmake)
if(MSHAPE_HAVE_GLOO)
  set_source_files_properties(distributed.cpp PROPERTIES COMPILE_DEFINITIONS MSHAPE_HAVE_GLOO=1)
endif()
