#include "feeler/model/measurement_model.h"

#include "feeler/common/check.h"

namespace feeler::model {

bool MeasurementModel::Parameters::IsValid(std::string* error) const {
  std::string e;
  if (!(length_m > 0))
    e = "measurement model: length_m must be > 0";
  else if (!(EI_N_m2 > 0))
    e = "measurement model: EI_N_m2 must be > 0";
  else if (!(tip_radius_m >= 0))
    e = "measurement model: tip_radius_m must be >= 0";
  else if (!(rod_radius_m >= 0))
    e = "measurement model: rod_radius_m must be >= 0";
  if (error) *error = e;
  return e.empty();
}

MeasurementModel::MeasurementModel(const Parameters& parameters,
                                   const ElasticaTable* table)
    : p_(parameters), table_(table) {
  std::string error;
  FEELER_CHECK(p_.IsValid(&error)) << "MeasurementModel: " << error;
  FEELER_CHECK(p_.chord != Chord::kElastica || table_ != nullptr)
      << "MeasurementModel: the elastica chord needs a table";
}

}  // namespace feeler::model
